"""Experiment helper (not a test module): record tracker input with a changed front end.

``replay_tracker.py --record`` records with the default configuration; this records with the
``--set`` overrides (e.g. the motion detector's ``long_lags_s``) into ``--cache DIR``, so that
``replay_seeds.py`` (with ``TRK_CACHE=DIR``) replays tracker seeds on the changed detector's output.

Run: ``/work/venv/bin/python tests/tracking/pers_record.py LOG... --cache DIR [--set JSON]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import replay_tracker  # sibling script
from frontend_harness import log_arguments  # sibling script


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", type=Path, required=True)
    args, cfg, a = log_arguments(ap)
    replay_tracker.CACHE = args.cache
    for log in args.logs:
        t0 = time.process_time()
        data = replay_tracker.record(log, cfg, a)
        print(f"{log.name}: {len(data['scans'])} scans, {time.process_time() - t0:.0f} s CPU", flush=True)


if __name__ == "__main__":
    main()
