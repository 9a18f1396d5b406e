"""Experiment helper (not a test module): the tracker's identity hand-over (``Tracker.handovers``,
``TrackerConfig.handover_s``) scored on the replays, as the front end would report it.

Each (log, tracker seed) is replayed once (``replay_tracker.replay``); the observations are then
relabelled by the tracker's own decisions (a new track's rows take the id it continues; an id is
persistent when one of its pieces is) and scored again. Prints MOTA / IDF1 / false positives /
moving persistent / clutter before and after, the hand-overs a log and how many of them join
tracks whose majority objects (CLEAR MOT matches) agree or differ.

Run (from tests/tracking): ``python handover_replay.py LOG [LOG ...] --seeds 4 --set
'{"tracker": {"handover_s": 10.0}}'``
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import replay_tracker as R  # sibling script
from replay_tracker import load, moving_events, over_seeds, score, seeded_parser

from trackstamp.config import TrackstampConfig
from trackstamp.tracking.tracker import Tracker

_DECIDED: dict = {}
_finish = Tracker.finish


def _finish_keeping_handovers(self):
    _DECIDED["map"] = self.handovers
    return _finish(self)


Tracker.finish = _finish_keeping_handovers  # this script's processes only


def relabel(obs: pd.DataFrame, tracks: pd.DataFrame, handovers: dict[int, int]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(observations with each continued track's rows under the id it continues, tracks with that
    id persistent when one of its pieces is)."""
    o = obs.assign(track_id=[handovers.get(t, t) for t in obs.track_id])
    pers = tracks.set_index("track_id").persistent
    tr = tracks.copy()
    for new, old in handovers.items():
        if bool(pers.get(new, False)):
            tr.loc[tr.track_id == old, "persistent"] = True
    return o.drop_duplicates(["t_s", "track_id"], keep="first"), tr


def one(job: tuple[str, int, str]) -> tuple:
    from threadpoolctl import threadpool_limits

    from trackstamp.learning.profile import load_default_profile

    log, seed, overrides = job
    log = Path(log)
    with threadpool_limits(1):
        a = load_default_profile().transition_array()
        cfg = TrackstampConfig().updated(json.loads(overrides)).updated({"tracker": {"random_state": seed}})
        data = load(log, TrackstampConfig(), a)
        obs, tracks, ms = R.replay(data, cfg, a)
    ho = _DECIDED["map"]
    before = score(log, data, obs, tracks)
    after = score(log, data, *relabel(obs, tracks, ho))
    _, _, _, ev = moving_events(log, data, obs, tracks)
    codes = pd.factorize(obs["track_id"])[1]
    m = ev[ev.Type.isin(["MATCH", "SWITCH"])]
    maj = pd.Series(m.OId.to_numpy(), index=codes[m.HId.astype(int).to_numpy()]).groupby(level=0).agg(
        lambda s: s.value_counts().index[0])
    known = [(n, o) for n, o in ho.items() if n in maj.index and o in maj.index]
    agree = sum(maj[n] == maj[o] for n, o in known)
    row = [log.name, seed]
    for key in ("mota", "idf1", "num_false_positives"):
        row += [before["moving"][key], after["moving"][key]]
    for key in ("fraction_moving_persistent", "fraction_static_persistent"):
        row += [(before["persistency"] or {}).get(key), (after["persistency"] or {}).get(key)]
    return (*row, len(ho), agree, len(known) - agree, ms)


def main() -> None:
    args = seeded_parser(4, "parquet of the per-log rows").parse_args()
    cols = ["log", "seed", "mota0", "mota1", "idf0", "idf1", "fp0", "fp1", "mov_pers0", "mov_pers1", "clutter0",
            "clutter1", "handovers", "same_object", "other_object", "ms"]
    df = pd.DataFrame(over_seeds(one, args), columns=cols)
    pd.set_option("display.width", 250)
    print(df.round(4).to_string())
    print(df.drop(columns=["log", "seed"]).mean().round(4).to_string())
    if args.out:
        df.to_parquet(args.out)


if __name__ == "__main__":
    main()
