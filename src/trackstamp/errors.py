"""Errors that mean "the input is bad": the CLI turns them into one line and exit status 2."""

from __future__ import annotations


class InputError(Exception):
    """Bad input (file, topic, message, option). The message is one line naming what and where."""

    def __init__(self, message: str, *, path: object = None, topic: str | None = None,
                 index: int | None = None) -> None:
        parts = []
        if path is not None:
            parts.append(str(path))
        if topic is not None:
            parts.append(f"topic {topic}")
        if index is not None:
            parts.append(f"message {index}")
        prefix = ": ".join([", ".join(parts)]) if parts else ""
        text = f"{prefix}: {message}" if prefix else message
        super().__init__(" ".join(text.split()))
        self.path, self.topic, self.index = path, topic, index
