"""Caption files and label-derived default captions for the curation pipeline.

Caption files (both formats may hold several captions per clip; all are kept as paraphrases):

JSON (`captions.json`): an object mapping a clip key to a list of captions, or to an object with
`captions` and an optional `skeleton_type` (the unit of balanced sampling)::

    {"biped_0/walk_0.bvh": ["A person walks forward.", "A person walks straight ahead."],
     "Chicken_Walk": ["A chicken walks."],
     "fox/Pounce.glb": {"captions": ["A fox pounces forward."], "skeleton_type": "fox"}}

CSV (`captions.csv`): a `clip,caption` header (optional) and one row per caption; repeated clip
keys add paraphrases::

    clip,caption
    biped_0/walk_0.bvh,A person walks forward.
    biped_0/walk_0.bvh,A person walks straight ahead.

A clip key is, in the order tried: the clip path relative to the caption file's folder (with or
without the suffix, `/` separators), the clip path relative to its source root (same two forms),
then the file stem. A glTF file with several animations is captioned per animation by
`<key>#<animation name>` (any of the forms above), falling back to the file's key.

Label-derived defaults, used when no caption file names a clip: the clip label (file stem minus
the character prefix of Truebones-style `<Character>_<Label>`, or the Mixamo file name minus
counters like " (2)") is split on `_`, `-`, spaces and CamelCase and turned into a sentence:
`Chicken_Walk.bvh` -> "A chicken walks.", `Chicken_EggLaying.bvh` -> "A chicken lays an egg.",
Mixamo `Standard Run.bvh` -> "A person runs."; unknown labels give
"A chicken performs a <label> motion.".
"""
from __future__ import annotations

import csv
import dataclasses
import json
import re
from pathlib import Path, PurePosixPath
from typing import Sequence

from unimate_jax.errors import UnimateError

CAPTION_FILE_NAMES = ("captions.json", "captions.csv")


class CaptionError(UnimateError, ValueError):
    """A malformed caption file (names the file and line or key)."""


@dataclasses.dataclass(frozen=True)
class CaptionEntry:
    """Captions of one clip key, plus an optional skeleton type override."""

    captions: tuple[str, ...]
    skeleton_type: str | None = None


# ----------------------------------------------------------------------------- caption files
def load_caption_file(path) -> dict[str, CaptionEntry]:
    """Reads a `.json` or `.csv` caption file into {key: CaptionEntry} (keys as written)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise CaptionError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    if path.suffix.lower() == ".json":
        return _parse_json(path, text)
    if path.suffix.lower() == ".csv":
        return _parse_csv(path, text)
    raise CaptionError(f"{path}: unknown caption file type {path.suffix!r} (expected .json or .csv)")


def _clean_caption(path, where: str, caption) -> str:
    if not isinstance(caption, str):
        raise CaptionError(f"{path}: {where}: caption must be a string, got {type(caption).__name__}")
    caption = " ".join(caption.split())
    if not caption:
        raise CaptionError(f"{path}: {where}: empty caption")
    return caption


def _parse_json(path: Path, text: str) -> dict[str, CaptionEntry]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise CaptionError(f"{path}: line {e.lineno}: invalid JSON ({e.msg})") from None
    if not isinstance(data, dict):
        raise CaptionError(f"{path}: expected a JSON object mapping clip keys to caption lists, "
                           f"got {type(data).__name__}")
    out = {}
    for key, value in data.items():
        skeleton_type = None
        if isinstance(value, dict):
            unknown = sorted(set(value) - {"captions", "skeleton_type"})
            if unknown:
                raise CaptionError(f"{path}: key {key!r}: unknown field {unknown[0]!r} "
                                   f"(expected 'captions' and optionally 'skeleton_type')")
            skeleton_type = value.get("skeleton_type")
            if skeleton_type is not None and not (isinstance(skeleton_type, str) and skeleton_type.strip()):
                raise CaptionError(f"{path}: key {key!r}: skeleton_type must be a non-empty string")
            value = value.get("captions", [])
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            raise CaptionError(f"{path}: key {key!r}: expected a non-empty list of captions")
        caps = tuple(_clean_caption(path, f"key {key!r}", c) for c in value)
        out[str(key)] = CaptionEntry(caps, skeleton_type.strip() if skeleton_type else None)
    return out


def _parse_csv(path: Path, text: str) -> dict[str, CaptionEntry]:
    rows: dict[str, list[str]] = {}
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if lineno == 1 and [c.strip().lower() for c in row[:2]] == ["clip", "caption"]:
            continue
        if len(row) != 2:
            raise CaptionError(f"{path}: line {lineno}: expected 2 columns 'clip,caption', got {len(row)} "
                               "(quote captions that contain commas)")
        key = row[0].strip()
        if not key:
            raise CaptionError(f"{path}: line {lineno}: empty clip key")
        rows.setdefault(key, []).append(_clean_caption(path, f"line {lineno}", row[1]))
    return {k: CaptionEntry(tuple(v)) for k, v in rows.items()}


def _key_forms(rel: PurePosixPath) -> list[str]:
    forms = [rel.as_posix()]
    if rel.suffix:
        forms.append(rel.with_suffix("").as_posix())
    return forms


class CaptionIndex:
    """Caption files of a curation run, with the key-matching rules of the module docstring."""

    def __init__(self):
        self._files: list[tuple[Path, dict[str, CaptionEntry]]] = []

    def add_file(self, path) -> int:
        """Adds a caption file; returns its number of keys."""
        path = Path(path)
        entries = load_caption_file(path)
        self._files.append((path.resolve().parent, entries))
        return len(entries)

    @property
    def num_files(self) -> int:
        return len(self._files)

    def lookup(self, file: Path, source_root: Path, animation: str | None = None) -> CaptionEntry | None:
        """The entry for a clip file (and animation name for multi-animation glTF), or None."""
        file = Path(file).resolve()
        candidates_per_file = []
        for folder, entries in self._files:
            forms = []
            for base in (folder, Path(source_root).resolve()):
                try:
                    forms += _key_forms(PurePosixPath(file.relative_to(base).as_posix()))
                except ValueError:
                    pass
            forms.append(file.stem)
            candidates_per_file.append((entries, forms))
        suffixes = ([f"#{animation}"] if animation else []) + [""]
        for suffix in suffixes:
            for entries, forms in candidates_per_file:
                for form in forms:
                    hit = entries.get(form + suffix)
                    if hit is not None:
                        return hit
        return None


# ----------------------------------------------------------------------------- label-derived defaults
_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+")
_COUNTER = re.compile(r"\s*\(\d+\)\s*$")

# base verb -> third person phrase; gerunds are recognised through _GERUNDS.
_VERBS = {
    "walk": "walks", "run": "runs", "jog": "jogs", "sprint": "sprints", "trot": "trots",
    "gallop": "gallops", "jump": "jumps", "hop": "hops", "leap": "leaps", "idle": "stands idle",
    "stand": "stands", "sit": "sits down", "lie": "lies down", "sleep": "sleeps", "rest": "rests",
    "attack": "attacks", "bite": "bites", "peck": "pecks", "eat": "eats", "drink": "drinks",
    "die": "dies", "death": "dies", "fall": "falls", "fly": "flies", "glide": "glides",
    "swim": "swims", "turn": "turns", "roar": "roars", "howl": "howls", "growl": "growls",
    "look": "looks around", "lay": "lays", "crawl": "crawls", "climb": "climbs", "dance": "dances",
    "wave": "waves", "kick": "kicks", "punch": "punches", "hit": "gets hit", "roll": "rolls",
    "spin": "spins", "land": "lands", "takeoff": "takes off", "flap": "flaps its wings",
    "slither": "slithers", "strike": "strikes", "lunge": "lunges", "pounce": "pounces",
    "shake": "shakes", "stretch": "stretches", "scratch": "scratches", "sniff": "sniffs",
    "dodge": "dodges", "strafe": "strafes", "step": "steps", "wag": "wags its tail",
    "scream": "screams", "call": "calls", "cry": "cries", "graze": "grazes", "dig": "digs",
    "throw": "throws", "push": "pushes", "pull": "pulls", "carry": "carries", "pick": "picks up",
}
_GERUNDS = {
    "walking": "walk", "running": "run", "jogging": "jog", "sprinting": "sprint", "trotting": "trot",
    "galloping": "gallop", "jumping": "jump", "hopping": "hop", "leaping": "leap", "standing": "stand",
    "sitting": "sit", "lying": "lie", "sleeping": "sleep", "resting": "rest", "attacking": "attack",
    "biting": "bite", "pecking": "peck", "eating": "eat", "drinking": "drink", "dying": "die",
    "falling": "fall", "flying": "fly", "gliding": "glide", "swimming": "swim", "turning": "turn",
    "roaring": "roar", "howling": "howl", "growling": "growl", "looking": "look", "laying": "lay",
    "crawling": "crawl", "climbing": "climb", "dancing": "dance", "waving": "wave", "kicking": "kick",
    "punching": "punch", "rolling": "roll", "spinning": "spin", "landing": "land", "flapping": "flap",
    "slithering": "slither", "striking": "strike", "lunging": "lunge", "pouncing": "pounce",
    "shaking": "shake", "stretching": "stretch", "scratching": "scratch", "sniffing": "sniff",
    "dodging": "dodge", "strafing": "strafe", "stepping": "step", "wagging": "wag",
    "screaming": "scream", "calling": "call", "crying": "cry", "grazing": "graze", "digging": "dig",
    "throwing": "throw", "pushing": "push", "pulling": "pull", "carrying": "carry", "picking": "pick",
}
_ADVERBS = {"fast": "fast", "slow": "slowly", "quick": "quickly", "left": "to the left",
            "right": "to the right", "forward": "forward", "forwards": "forward", "backward": "backward",
            "backwards": "backward", "back": "backward", "up": "up", "down": "down",
            "inplace": "in place", "loop": "", "standard": "", "cycle": "", "anim": "", "take": ""}
_SKIP_WORDS = {"loop", "standard", "cycle", "anim", "take", "mixamo", "com"}


def label_words(label: str) -> list[str]:
    """Lowercase words of a clip label: split on `_ - .` and spaces and CamelCase, digits dropped."""
    label = _COUNTER.sub("", label)
    words = []
    for chunk in re.split(r"[\s_\-.]+", label):
        words += [w.lower() for w in _CAMEL.findall(chunk)]
    return words


def _article(phrase: str) -> str:
    return ("an " if phrase[:1].lower() in "aeiou" else "a ") + phrase


def subject_from_type(skeleton_type: str | None) -> str:
    """'BrownBear' -> 'brown bear'; None or empty -> 'character'."""
    if not skeleton_type:
        return "character"
    words = label_words(skeleton_type)
    return " ".join(words) if words else "character"


def label_phrase(words: Sequence[str]) -> str | None:
    """The verb phrase for a label's words ('egg laying' -> 'lays an egg'), None if no verb."""
    words = [w for w in words if w not in _SKIP_WORDS]
    if not words:
        return None
    joined = "".join(words)
    if joined in ("tpose", "apose", "bindpose", "restpose"):
        return f"stands in {'an' if joined[0] == 'a' else 'a'} {joined[0].upper()}-pose"
    verbs = [i for i, w in enumerate(words) if w in _VERBS or w in _GERUNDS]
    if not verbs:
        return None
    # Prefer an action over "idle" (IdlePecking -> pecks in place).
    main = next((i for i in verbs if _GERUNDS.get(words[i], words[i]) != "idle"), verbs[0])
    verb = _GERUNDS.get(words[main], words[main])
    phrase = [_VERBS[verb]]
    before = [w for k, w in enumerate(words[:main]) if k not in verbs or w != "idle"]
    after = words[main + 1:]
    obj = [w for w in before if w not in _ADVERBS]
    adverbs = [_ADVERBS[w] for w in before + after if w in _ADVERBS and _ADVERBS[w]]
    rest = [w for w in after if w not in _ADVERBS and w not in _VERBS and w not in _GERUNDS]
    if obj:
        phrase.append(_article(" ".join(obj)))
    phrase += rest + adverbs
    if "idle" in words and verb != "idle":
        phrase.append("in place")
    return " ".join(p for p in phrase if p)


def default_captions(label: str, subject: str) -> tuple[str, ...]:
    """Label-derived captions: ('A chicken walks.', 'The chicken walks.') style paraphrases."""
    words = label_words(label)
    phrase = label_phrase(words)
    subject = subject.strip() or "character"
    if phrase is None:
        motion = " ".join(w for w in words if w not in _SKIP_WORDS) or "short"
        return (f"{_article(subject).capitalize()} performs {_article(motion)} motion.",
                f"The {subject} performs {_article(motion)} motion.")
    return (f"{_article(subject).capitalize()} {phrase}.", f"The {subject} {phrase}.")


def clip_label(stem: str, skeleton_type: str | None) -> str:
    """The motion label of a file stem: `Chicken_Walk` -> `Walk` when the prefix is the character."""
    stem = _COUNTER.sub("", stem)
    if skeleton_type and "_" in stem:
        prefix, rest = stem.split("_", 1)
        if prefix.lower() == skeleton_type.lower() and rest:
            return rest
    return stem
