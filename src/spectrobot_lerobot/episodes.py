"""Per-episode labels of the shake-sort task: which box it was, which bin it went to, success.

One JSON object per line in a file named `spectrobot_episodes.jsonl`, written next to what produced the
episodes (a `lerobot-eval --output_dir`, a rollout dataset's root):

    {"episode": 3, "true": "7_nuts", "chosen": "7_spacers", "success": false, "condition": "dragonfly"}

`episode` is the number the dataset (or lerobot-eval) gives the episode: 0, 1, 2, ... in order.
`chosen: null` means the box never reached a bin: a failure, and not part of the confusion matrix.
Optional: `condition` (readers default it to the name of the file's folder), `seed` (the reset seed
lerobot-eval gave the env), `steps` (control steps the episode ran), `lifted` (the box was ever lifted off
the table: a box that was lifted but never reached a bin was "not delivered", one that was not is a grasp
failure) and `peak_g` (the held box's largest vertical acceleration, in g: whether it was shaken).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

CONTENT_CLASSES = ("empty", "1_spacer", "7_spacers", "7_nuts")
EPISODES_FILENAME = "spectrobot_episodes.jsonl"


@dataclass(frozen=True)
class EpisodeLabel:
    episode: int
    true: str  # the box's content, one of CONTENT_CLASSES
    chosen: str | None  # the bin the box was delivered to; None: never delivered
    success: bool
    condition: str | None = None
    seed: int | None = None
    steps: int | None = None
    lifted: bool | None = None
    peak_g: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.episode, bool) or not isinstance(self.episode, int) or self.episode < 0:
            raise ValueError(f"episode={self.episode!r} is invalid: it must be a whole number >= 0")
        if self.true not in CONTENT_CLASSES:
            raise ValueError(f"true={self.true!r} is invalid: allowed {list(CONTENT_CLASSES)}")
        if self.chosen is not None and self.chosen not in CONTENT_CLASSES:
            raise ValueError(f"chosen={self.chosen!r} is invalid: allowed {list(CONTENT_CLASSES)} or null "
                             "(never delivered)")
        if not isinstance(self.success, bool):
            raise ValueError(f"success={self.success!r} is invalid: it must be true or false")
        if self.success and self.chosen != self.true:
            raise ValueError(f"episode {self.episode}: success=true but the {self.true!r} box went to "
                             f"{self.chosen!r}; a success is a delivery to the box's own bin")
        if self.condition is not None and not isinstance(self.condition, str):
            raise ValueError(f"condition={self.condition!r} is invalid: it must be a string")
        for name in ("seed", "steps"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
                raise ValueError(f"{name}={value!r} is invalid: it must be a whole number >= 0 or absent")
        if self.lifted is not None and not isinstance(self.lifted, bool):
            raise ValueError(f"lifted={self.lifted!r} is invalid: it must be true, false or absent")
        if self.peak_g is not None and (isinstance(self.peak_g, bool) or not isinstance(self.peak_g, int | float)
                                        or not math.isfinite(self.peak_g) or self.peak_g < 0):
            raise ValueError(f"peak_g={self.peak_g!r} is invalid: it must be a finite number >= 0 or absent")

    @property
    def delivered(self) -> bool:
        return self.chosen is not None

    @property
    def fate(self) -> str:
        """"delivered", "not delivered" (lifted, never released over a bin) or "grasp failure" (never
        lifted); "not delivered" also when a label does not say whether the box was lifted."""
        if self.delivered:
            return "delivered"
        return "grasp failure" if self.lifted is False else "not delivered"

    def to_json(self) -> str:
        values = {k: v for k, v in asdict(self).items() if v is not None or k == "chosen"}
        return json.dumps(values)


def episodes_file(path: str | Path) -> Path:
    """`path` itself if it names a file, else the labels file inside the folder `path`."""
    path = Path(path)
    return path if path.suffix == ".jsonl" else path / EPISODES_FILENAME


def write_episode(path: str | Path, episode: int, true: str, chosen: str | None, success: bool | None = None,
                  condition: str | None = None, seed: int | None = None, steps: int | None = None,
                  lifted: bool | None = None, peak_g: float | None = None) -> EpisodeLabel:
    """Append one episode's label to `path` (a folder or a .jsonl file), creating it if needed.
    `success` defaults to "delivered to the box's own bin"."""
    label = EpisodeLabel(episode, true, chosen, chosen == true if success is None else success, condition, seed,
                         steps, lifted, None if peak_g is None else round(float(peak_g), 3))
    target = episodes_file(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with target.open("a", encoding="utf-8") as f:
        f.write(label.to_json() + "\n")  # one write per line: concurrent writers never interleave a line
    return label


def find_episode_files(paths: Iterable[str | Path]) -> list[Path]:
    """Label files named by `paths`: files as given, folders searched recursively."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.rglob(EPISODES_FILENAME))
            if not found:
                raise FileNotFoundError(f"{p}: no {EPISODES_FILENAME} in this folder or below")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    return list(dict.fromkeys(f.resolve() for f in files))


def read_episodes(paths: str | Path | Iterable[str | Path]) -> list[EpisodeLabel]:
    """Every label in the files or folders `paths`; a label without `condition` gets its file's folder
    name. Errors name the file and line."""
    if isinstance(paths, str | Path):
        paths = [paths]
    labels: list[EpisodeLabel] = []
    for file in find_episode_files(paths):
        try:
            text = file.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{file}: not a UTF-8 text file of JSON lines ({exc.reason} at byte {exc.start})"
                             ) from None
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                values = json.loads(line)
                if not isinstance(values, dict):
                    raise ValueError("each line must be a JSON object")
                unknown = set(values) - {"episode", "true", "chosen", "success", "condition", "seed", "steps", "lifted",
                                          "peak_g"}
                if unknown:
                    raise ValueError(f"unknown keys {sorted(unknown)}")
                values.setdefault("condition", None)
                values["condition"] = values["condition"] or file.parent.name
                labels.append(EpisodeLabel(**values))
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{file}:{number}: {exc}") from None
    return labels
