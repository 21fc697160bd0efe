"""Joint-name standardisation and facing-pair selection (paper appendix, "Joint Name
Standardization" and "Facing-Direction Joint-Pair Selection").

The paper runs an LLM with two system prompts; this module implements the prompts' rules as
deterministic code (the paper's own fallback is "a deterministic rule-based cleaner over the same
vocabulary"). Rule numbers in the docstrings refer to the prompt's CLEAN list (1-10), its
ALIASES & TYPOS list, and the facing prompt's STEPS 1-4 and invariants I1-I6.

Standardisation is a few ordered passes over each raw name:
  1. string passes: digits-only names copied through (rule 8), '(mirrored)', '<ns>:' namespaces
     (rule 2), a trailing '.x' (rule 1), 'Bip<digits>' containers (rule 3);
  2. tokenisation of CamelCase / snake_case / dotted / spaced names into words, digit groups and
     side tokens (rule 5; the last side token wins, which is the suffix-overrides-prefix
     PRECEDENCE);
  3. a greedy longest-match of consecutive words against one translation table of roots,
     aliases, compounds and Japanese roots (rules 6, 7, 9, ALIASES); every word that is not in
     the table (rig prefixes, Maya suffixes, asset names, counters: rules 2-4) is dropped;
  4. assembly of the label from the LAST anatomical part (the most specific one: 'HandIndex1'
     is a finger, 'Hips L Finger0' a thumb) with its modifiers: side, quadruped marker,
     Inner/Middle/Outer, Upper/Lower, Twist, End (rule 10 and the COMPOSED labels).

Pure Python; a 200-joint rig standardises in about 3 ms (per-name results are cached, so a
repeated rig costs about 0.1 ms).
"""
from __future__ import annotations

import dataclasses
import functools
import re
from typing import Sequence

from unimate_jax.errors import UnimateError


class JointNameError(UnimateError, ValueError):
    """Bad input to the name rules: a non-string name, an empty rig, mismatched lengths."""


# ---------------------------------------------------------------------------------------------
# Canonical vocabulary (the prompt's CANONICAL VOCABULARY, in its order).

VOCABULARY: tuple[str, ...] = (
    # Core
    "Pelvis", "Hips", "Spine", "Ribcage", "Neck", "Head", "Skull", "Skull Base", "Head End",
    "Body", "Upper Body", "Lower Body", "Chest", "Abdomen", "Waist", "Collar", "Hip", "Belly",
    "Root", "Center",
    # Arm
    "Shoulder", "Scapula", "Arm", "Upper Arm", "Forearm", "Elbow", "Wrist", "Hand", "Palm",
    # Leg
    "Thigh", "Shin", "Leg", "Knee", "Ankle", "Foot", "Heel", "Toe", "Paw", "Hoof", "Fetlock",
    "Cannon", "Metacarpus", "Phalanges", "Pastern",
    # Finger
    "Finger", "Thumb Finger", "Index Finger", "Middle Finger", "Ring Finger", "Pinky Finger",
    # Head
    "Jaw", "Upper Jaw", "Lower Jaw", "Tongue", "Ear", "Eye", "Eyeball", "Eyebrow", "Eyelid",
    "Mouth", "Lip", "Upper Lip", "Lower Lip", "Nose", "Muzzle", "Chin", "Cheek",
    # Appendage
    "Tail", "Wing", "Feather", "Antenna", "Barbel", "Tentacle", "Claw", "Hand Claw", "Fang",
    "Mandible", "Large Mandible", "Lower Mandible", "Pincer", "Stinger", "Appendage",
    # Fins
    "Fin", "Pectoral Fin", "Pelvic Fin", "Dorsal Fin", "Caudal Fin", "Anal Fin", "Gill",
    # Coat / Equipment
    "Mane", "Fur", "Whisker", "Shell", "Dorsal Plate", "Crest", "Horn", "Reins", "Halter",
    # Quadruped
    "Front Leg", "Middle Leg", "Hind Leg", "Front Paw", "Back Paw", "Front Hoof", "Rear Hoof",
    "Front Shoulder", "Back Hip",
    # Physics
    "Twist", "Upper Arm Twist", "Forearm Twist", "Thigh Twist", "Shin Twist", "Thigh Muscle",
    "Neck Muscle", "Tail Twist", "Jiggle", "Handle", "IK Chain", "Bone",
)
_VOCAB_INDEX = {v.lower(): i for i, v in enumerate(VOCABULARY)}
BONE_INDEX = _VOCAB_INDEX["bone"]
_VOCAB_SET = frozenset(VOCABULARY)

# ---------------------------------------------------------------------------------------------
# Translation table: compact lowercase word sequence ('upperarm' matches 'UpperArm', 'upper_arm',
# 'upperarm') -> canonical part.

_PARTS: dict[str, str] = {}


def _add(label: str, *keys: str) -> None:
    for k in keys:
        _PARTS[k] = label


# Vocabulary terms match themselves ('Skull Base' <- 'skullbase', 'SkullBase', 'skull_base').
for _term in VOCABULARY:
    _add(_term, _term.lower().replace(" ", ""))
del _PARTS["twist"]  # a modifier of the part before it ('calf_twist' -> 'Shin Twist'), rule 6
# Rule 6: body-part roots and Unreal / Mixamo / Maya short forms.
_add("Shoulder", "clavicle", "collar", "collarbone", "clav")
_add("Upper Arm", "upperarm", "uparm")
_add("Forearm", "lowerarm", "lowarm", "forearm")
_add("Thigh", "thigh", "upleg", "upperleg")
_add("Shin", "calf", "lowleg", "lowerleg", "shin")
_add("Toe", "toe", "toes", "toebase", "ball")
_add("Head", "headtop")  # mixamo 'HeadTop_End' -> 'Head End'
_add("Upper Jaw", "topjaw")  # rule 7 example
_add("Pectoral Fin", "pectoral")
_add("Pelvic Fin", "pelvicfin")
_add("Dorsal Fin", "dorsal")
_add("Caudal Fin", "caudal")
_add("Anal Fin", "anal")
_add("Wrist Back", "wristback")  # COMPOSED labels of the prompt
_add("Elbow Back", "elbowback")
# Finger roots (rule 6) with or without the word 'Finger'; Little=Pinky (ALIASES).
for _root, _label in (("thumb", "Thumb Finger"), ("index", "Index Finger"),
                      ("middle", "Middle Finger"), ("ring", "Ring Finger"),
                      ("pinky", "Pinky Finger"), ("pinkie", "Pinky Finger"),
                      ("little", "Pinky Finger")):
    _add(_label, _root, _root + "finger")
# ALIASES & TYPOS.
_add("Spine", "spline")
_add("Skull", "scull")
_add("Neck", "nek")
_add("Tail", "tai")
_add("Tongue", "tone", "thouge", "tunge")
_add("Eyelid", "eyeleds", "eyelids")
_add("Fetlock", "horselink")
_add("Cannon", "largecannon")
_add("Pastern", "phalanxprima")
_add("Phalanges", "phalangesmanus", "phalanx")
_add("Front Leg", "foreleg")
_add("Hind Leg", "hindleg")
_add("Finger", "digit")
_add("Mane", "hair")
_add("Root", "locator", "trajectory", "cog")
_add("Mandible", "clip", "shall")
_add("Pincer", "pliers", "piers")
_add("Antenna", "feeler", "antennae")
_add("Barbel", "feelers")
_add("Crest", "ponitail")
# A few plain-English synonyms that are not in the prompt but leave no doubt about the part.
_add("Center", "centre")
_add("Mouth", "beak")
_add("Eyebrow", "brow")
_add("Eyelid", "lid")
_add("Foot", "feet")
# Rule 9: Japanese romaji roots (Alligator / Pirrana / Tukan rigs).
_JAPANESE = {
    "momo": "Thigh", "hiza": "Knee", "ashi": "Foot", "hiji": "Elbow", "te": "Hand",
    "kata": "Shoulder", "mune": "Chest", "hara": "Abdomen", "koshi": "Hips", "kosi": "Hips",
    "kubi": "Neck", "atama": "Head", "kao": "Head", "ago": "Jaw",
    "sippo": "Tail", "shippo": "Tail", "o": "Tail",
    "munabire": "Pectoral Fin", "harabire": "Pelvic Fin", "sebire": "Dorsal Fin",
    "obire": "Caudal Fin", "shiribire": "Anal Fin", "era": "Gill",
}
_PARTS.update(_JAPANESE)
# Rule 7: words that are the part whatever follows them ('Hair01', 'PonytailA', 'Cape_mid').
_PREFIX_PARTS = (("ponytail", "Appendage"), ("hair", "Mane"), ("mane", "Mane"),
                 ("cape", "Appendage"), ("cloth", "Appendage"), ("skirt", "Appendage"))
_MAX_WORDS = 3  # longest compound, in words ('Fore Arm Twist' -> 'Forearm Twist')

# Modifier words (rules 5, 7 and the COMPOSED labels).
_VERTICAL = {"upper": "Upper", "up": "Upper", "top": "Upper",
             "lower": "Lower", "low": "Lower", "bottom": "Lower"}
_POSITION = {"inner": "Inner", "outer": "Outer", "middle": "Middle", "mid": "Middle"}
_MARKER = {"f": "Front", "front": "Front", "b": "Back", "back": "Back",
           "hind": "Hind", "rear": "Rear"}
_TWIST = {"twist"}
_END = {"end", "nub", "tip"}
_SEGMENT = {"metacarpal", "proximal", "medial", "intermediate", "distal", "tip"}  # rule 6c
_SIDES = {"l": "Left", "lt": "Left", "left": "Left", "r": "Right", "rt": "Right", "right": "Right"}
_FINGERS_0 = ("Thumb Finger", "Index Finger", "Middle Finger", "Ring Finger", "Pinky Finger")

# ---------------------------------------------------------------------------------------------
# String passes (rules 1-3, 8).

_DIGITS_ONLY = re.compile(r"^_?\d+$")
_MIRRORED = re.compile(r"\(mirrored\)", re.IGNORECASE)
_NAMESPACE = re.compile(r"^.*:")
_CENTER_X = re.compile(r"\.x$")
_BIP = re.compile(r"bip\d+", re.IGNORECASE)
_SPACED_SIDE = re.compile(r"(?:^|\s)[LR](?:\s|$)")
_MIXAMO = re.compile(r"mixamo", re.IGNORECASE)
_UPLEG = re.compile(r"up[ _.\-]?leg", re.IGNORECASE)
# CamelCase-aware tokens: 'LFinger0' -> L, Finger, 0; 'HorseLink' -> Horse, Link; 'CS' -> CS.
_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


@dataclasses.dataclass
class _Word:
    low: str  # lowercase text
    pos: int  # index in the token stream
    digits_after: str | None  # a digit group glued to the word ('Finger01' -> '01')


def _tokenize(text: str) -> tuple[list[_Word], str | None]:
    """Words (sides and digit groups removed) and the side, last side token winning (rule 5)."""
    words: list[_Word] = []
    side = None
    prev_end, prev_word = -1, None
    for pos, m in enumerate(_TOKEN.finditer(text)):
        tok = m.group()
        low = tok.lower()
        if tok.isdigit():
            # Rule 1: digits are bookkeeping, except a group glued to 'Finger' (rules 6b, 6c).
            if prev_word is not None and prev_end == m.start():
                prev_word.digits_after = tok
            prev_word = None
        elif low in _SIDES:
            side = _SIDES[low]
            prev_word = None
        else:
            for prefix in ("left", "right"):  # all-lowercase 'lefthand'
                if low.startswith(prefix) and low[len(prefix):] in _PARTS:
                    side, low = _SIDES[prefix], low[len(prefix):]
                    break
            prev_word = _Word(low, pos, None)
            words.append(prev_word)
        prev_end = m.end()
    return words, side


def _lookup(key: str, single: bool) -> tuple[str, str | None] | None:
    """Part label (and a side from a Japanese trailing l/r) of a compact word sequence."""
    if key in _PARTS:
        return _PARTS[key], None
    if not single:
        return None
    if key.endswith("s") and key[:-1] in _PARTS and len(key) > 3:  # plurals: 'Ears', 'Horns'
        return _PARTS[key[:-1]], None
    if key[-1:] in ("l", "r") and key[:-1] in _JAPANESE:  # rule 9: 'momor' in lowercase rigs
        return _JAPANESE[key[:-1]], _SIDES[key[-1]]
    for prefix, label in _PREFIX_PARTS:
        if key.startswith(prefix):
            return label, None
    return None


@dataclasses.dataclass
class _Part:
    label: str
    pos: int  # token position of its first word
    vertical: str | None = None  # Upper / Lower right before it
    position: str | None = None  # Inner / Middle / Outer right before it


def _parse(words: list[_Word], biped: bool) -> tuple[list[_Part], dict, str | None]:
    """Greedy longest match of consecutive words into parts and modifiers (rules 6-9)."""
    parts: list[_Part] = []
    flags = {"twist": False, "end": False, "markers": []}  # markers: (pos, word)
    jp_side = None
    pending_vertical = pending_position = None
    segment = any(w.low in _SEGMENT for w in words)
    i = 0
    while i < len(words):
        w = words[i]
        hit = None
        for k in range(min(_MAX_WORDS, len(words) - i), 0, -1):
            run = words[i:i + k]
            if any(run[t + 1].pos != run[t].pos + 1 for t in range(k - 1)):
                continue  # compounds never span a digit or side token
            hit = _lookup("".join(x.low for x in run), k == 1)
            if hit is not None:
                break
        low = w.low
        if hit is not None and k == 1 and low == "middle":
            # 'Middle' is a finger root unless another part follows it ('MiddleToe', 'Mid_Claw').
            nxt = words[i + 1] if i + 1 < len(words) else None
            nxt_hit = _lookup(nxt.low, True) if nxt is not None else None
            if nxt_hit is not None and "Finger" not in nxt_hit[0]:
                hit = None
        if hit is not None:
            label, jside = hit
            jp_side = jside or jp_side
            last = run[-1]
            if label == "Finger" and last.digits_after:
                code = int(last.digits_after[0])
                if segment and 1 <= code <= 5:
                    label = _FINGERS_0[code - 1]  # rule 6c: 1-based mocap fingers
                elif biped and not segment and code <= 4:
                    label = _FINGERS_0[code]  # rule 6b: 0-based 3ds Max Biped codes
            parts.append(_Part(label, w.pos, pending_vertical, pending_position))
            pending_vertical = pending_position = None
            i += k
            continue
        if low in _VERTICAL:
            pending_vertical = _VERTICAL[low]
        elif low in _POSITION:
            pending_position = _POSITION[low]
        elif low in _MARKER:
            flags["markers"].append((w.pos, _MARKER[low]))
        elif low in _TWIST:
            flags["twist"] = True
        if low in _END:
            flags["end"] = True
        i += 1
    return parts, flags, jp_side


def _assemble(parts: list[_Part], flags: dict, side: str | None, shin_context: bool) -> str:
    """The label of the last part with its modifiers (rule 10, COMPOSED labels)."""
    if not parts:
        if flags["twist"]:
            return f"{side} Twist" if side else "Twist"
        return "Bone"  # rule 8: no clear anatomy
    # Placeholders only win when nothing else is there ('Neck_bone' -> 'Neck').
    part = next((p for p in reversed(parts) if p.label != "Bone"), parts[-1])
    base = part.label
    markers = [m for pos, m in flags["markers"] if pos < part.pos]
    marker = markers[-1] if markers else None
    if marker and f"{marker} {base}" in _VOCAB_SET:  # 'Front' + 'Shoulder' is one term
        base, marker = f"{marker} {base}", None
    if base == "Leg" and shin_context and not marker and not part.vertical:
        base = "Shin"  # rule 6: the mid-bone of the mixamo chain UpLeg -> Leg -> Foot
    if base == "Hip" and side is None and not marker:
        base = "Pelvis"  # 'Hip_01_41' -> 'Pelvis': an unsided hip is the pelvis
    vertical = part.vertical
    if vertical and not (f"{vertical} {base}" in _VOCAB_SET or base == "Eyelid"):
        vertical = None  # 'warmingUp_spine' -> 'Spine': no 'Upper Spine' in the vocabulary
    if base == "Bone":
        return "Bone"
    if base in ("Upper Lip", "Lower Lip"):
        vertical, base = base.split()
    if vertical and base == "Lip" and side:
        words = [vertical, side]  # prompt's composed 'Upper/Lower Left/Right Lip'
    else:
        words = [side] if side else []
        words += [marker] if marker else []
        words += [part.position] if part.position else []
        words += [vertical] if vertical else []
    words.append(base)
    if flags["twist"] and not base.endswith("Twist"):
        words.append("Twist")
    if flags["end"] and base != "Head End":
        words.append("End")
    return " ".join(w for w in words if w)



@functools.lru_cache(maxsize=65536)
def _standardize_one(raw: str, rig_upleg: bool) -> str:
    if _DIGITS_ONLY.match(raw):
        return raw  # rule 8 EXCEPTION: a rig with unnamed bones
    text = _MIRRORED.sub(" ", raw)
    shin_context = rig_upleg or bool(_MIXAMO.search(text))
    text = _NAMESPACE.sub("", text)  # rule 2 (nested namespaces too: everything up to the last ':')
    text = _CENTER_X.sub("", text.strip())  # rule 1: Blender '.x' center marker
    biped = bool(_BIP.search(text) or _SPACED_SIDE.search(text))
    text = _BIP.sub(" ", text)  # rule 3: 'Bip01_', 'Bip002 ', separator-free 'Bip001LFinger0'
    words, side = _tokenize(text)
    parts, flags, jp_side = _parse(words, biped)
    return _assemble(parts, flags, side or jp_side, shin_context)


def standardize(raw_names: Sequence[str]) -> list[str]:
    """Standardises one rig's joint names to the canonical vocabulary (rules 1-10).

    Args:
      raw_names: the rig's J raw joint names, passed together so rig-level context applies
        (a rig with an 'UpLeg' makes its bare 'Leg' bones shins, rule 6).
    Returns:
      J labels, one per input, order kept, never merged or deduplicated. Digits-only names are
      copied unchanged; everything else is Title Case without digits, '_' or '.'.

    Notes on rules the prompt leaves open, resolved deterministically:
      * Bare 'Finger<digits>' uses the 0-based 3ds Max Biped codes (rule 6b) only when the name
        itself is a Biped name: a 'Bip<digits>' container or a space-separated single-letter
        side ('Bip001 L Finger0', 'CMan0205-M4-CS_Hips L Finger0'). Elsewhere the code is just a
        chain index: 'NPC_L_Finger02' -> 'Left Finger' (the prompt's example).
      * A 'Finger<1-5>' with a segment word (Metacarpal ... Tip) is 1-based (rule 6c).
      * Several anatomical words in one name: the last (most specific) one is the label.
      * A placeholder ('Bone', 'joint', 'Xtra01') is plain 'Bone', without a side.
    """
    if isinstance(raw_names, (str, bytes)):
        raise JointNameError("standardize expects a sequence of joint names, got a single string")
    names = list(raw_names)
    if not names:
        raise JointNameError("standardize got an empty list of joint names (expected >= 1)")
    for i, n in enumerate(names):
        if not isinstance(n, str):
            raise JointNameError(f"joint name {i} is {type(n).__name__} {n!r}, expected str")
    rig_upleg = any(_UPLEG.search(n) for n in names)
    return [_standardize_one(n, rig_upleg) for n in names]


# ---------------------------------------------------------------------------------------------
# Name index descriptor N.

_SIDE_WORDS = {"Left", "Right"}


@functools.lru_cache(maxsize=65536)
def name_index(standard_name: str) -> int:
    """Index of a standardised label into `VOCABULARY` (the joint-name descriptor N).

    Side words are dropped, then the label, the label without ' End', and finally its longest
    trailing / leading word run are looked up ('Left Back Foot' -> 'Foot', 'Wrist Back' ->
    'Wrist', 'Right Front Shoulder' -> 'Front Shoulder'). Anything else, including digits-only
    labels, maps to 'Bone'.
    """
    if not isinstance(standard_name, str):
        raise JointNameError(f"name_index expects a str label, got {type(standard_name).__name__}")
    words = [w for w in standard_name.split() if w not in _SIDE_WORDS]
    if words and words[-1] == "End" and " ".join(words).lower() not in _VOCAB_INDEX:
        words = words[:-1]
    for n in range(len(words), 0, -1):  # longest run first; trailing runs before leading ones
        for run in (words[len(words) - n:], words[:n]):
            hit = _VOCAB_INDEX.get(" ".join(run).lower())
            if hit is not None:
                return hit
    return BONE_INDEX


# ---------------------------------------------------------------------------------------------
# Facing pair.

# The prompt's PRIORITY list, read literally left to right, top to bottom.
PRIORITY: tuple[str, ...] = (
    "thigh", "shoulder", "front shoulder", "back hip", "hip", "scapula",
    "upper arm", "arm", "front leg", "hind leg", "middle leg", "back leg", "wing", "leg",
    "pectoral fin", "pelvic fin", "fin", "gill",
    "pincer", "mandible", "large mandible", "lower mandible", "stinger", "claw", "hand claw",
    "antenna",
    "forearm", "shin", "knee", "elbow", "ankle", "wrist",
    "hand", "palm", "foot", "heel", "front paw", "back paw", "paw", "front hoof", "rear hoof",
    "hoof", "fetlock", "cannon", "metacarpus", "pastern", "toe",
    "thumb finger", "index finger", "middle finger", "ring finger", "pinky finger", "finger",
    "neck",
    "eye", "eyeball", "eyelid", "eyebrow", "ear", "horn", "cheek", "whisker", "fang", "barbel",
    "tentacle", "feather",
    "tail",
)
HEAD_NAMES = frozenset({"head", "skull", "skull base", "head end", "jaw", "upper jaw",
                        "lower jaw", "tongue", "muzzle", "nose", "chin"})
TAIL_NAMES = frozenset({"tail", "tail twist"})
_TRAILING_NUMBER = re.compile(r" \d+$")
_DIGIT_GROUP = re.compile(r"\d+")


@dataclasses.dataclass(frozen=True)
class FacingPair:
    """The joints whose left-to-right direction defines a rig's lateral facing axis.

    Attributes:
      right: index of the Right joint (the head joint when `body_axis`), None when empty.
      left: index of the Left joint (the tail joint when `body_axis`), None when empty.
      source: the paired part lowercased ('thigh', 'front shoulder'), 'body_axis' or 'empty'.
      body_axis: True iff the pair is the head -> tail axis of a rig without mirrored parts.
    """

    right: int | None
    left: int | None
    source: str
    body_axis: bool


def _clean(name: str) -> str:
    return _TRAILING_NUMBER.sub("", " ".join(name.split()))


def _signature(raw: str) -> tuple[int, ...]:
    # Digit groups compare as numbers so '01' and '1' are the same chain index.
    return tuple(int(g) for g in _DIGIT_GROUP.findall(raw))


def _match_rows(r_rows: list[int], l_rows: list[int], raw: Sequence[str]) -> tuple[int, int]:
    """STEP 2c: the only rows, else digit-signature tiers 1 and 2, else the first rows."""
    if len(r_rows) == 1 and len(l_rows) == 1:
        return r_rows[0], l_rows[0]
    for reduce in (lambda s: s, lambda s: s[:-1]):  # tier 1 full, tier 2 without the last group
        l_sigs = [reduce(_signature(raw[j])) for j in l_rows]
        for i in r_rows:
            sig = reduce(_signature(raw[i]))
            if sig in l_sigs:
                return i, l_rows[l_sigs.index(sig)]
    return r_rows[0], l_rows[0]


def facing_pair(standard_names: Sequence[str], raw_names: Sequence[str] | None = None) -> FacingPair:
    """Selects the facing joint pair of a rig (facing prompt STEPS 1-4).

    Args:
      standard_names: J standardised labels (from `standardize`).
      raw_names: the J raw names, used only for the digit signatures of STEP 2c (defaults to
        `standard_names`).
    Returns:
      A `FacingPair` satisfying I1-I6: a mirrored Right/Left pair of the highest-priority part
      (rule A), else the last head and last tail joints (rule B), else no pair (rule C).
    """
    std = list(standard_names)
    raw = list(raw_names) if raw_names is not None else std
    if len(std) != len(raw):
        raise JointNameError(
            f"facing_pair got {len(std)} standardised names but {len(raw)} raw names (expected equal)")
    for i, (s, r) in enumerate(zip(std, raw)):
        if not isinstance(s, str) or not isinstance(r, str):
            raise JointNameError(f"joint name {i} is not a str ({s!r}, {r!r})")
    clean = [" ".join(s.split()) for s in std]
    # STEP 1: buckets and OVERLAP of the side-less suffixes (case-insensitive).
    right = {i: _clean(c[len("Right "):]).lower() for i, c in enumerate(clean) if c.startswith("Right ")}
    left = {i: _clean(c[len("Left "):]).lower() for i, c in enumerate(clean) if c.startswith("Left ")}
    overlap = set(right.values()) & set(left.values())
    if overlap:  # STEP 2, rule A; HEAD and TAIL are not considered
        s = next((p for p in PRIORITY if p in overlap), None) or min(overlap)
        r_rows = [i for i, v in right.items() if v == s]
        l_rows = [i for i, v in left.items() if v == s]
        r, l = _match_rows(r_rows, l_rows, raw)
        return FacingPair(r, l, s, False)
    head = [i for i, c in enumerate(clean) if _clean(c).lower() in HEAD_NAMES]
    tail = [i for i, c in enumerate(clean) if _clean(c).lower() in TAIL_NAMES]
    if head and tail:  # STEP 3, rule B: the chain endpoints
        return FacingPair(head[-1], tail[-1], "body_axis", True)
    return FacingPair(None, None, "empty", False)  # STEP 4, rule C
