"""The released data's joint-name cleaning rules: raw bone names -> one anatomical vocabulary.

The released models embed each joint's *cleaned* name ('mixamorig:LeftUpLeg' -> 'Left Thigh',
'Bip01_R_Calf' -> 'Right Shin'), so a converted model must see names cleaned the same way.
`clean_name(raw)` / `clean_names(raws)` reproduce the official rule-based cleaner with no rig
family given (the Spider- and Pirrana/Tukan/Alligator-only branches need one, so they never
fire). Labels read `[Left |Right ]<part>[ End]`; "Bone" is the placeholder for rig noise.
"""
from __future__ import annotations

import re
from typing import Sequence


def _table(text: str) -> dict:
    """'key=value|key=value' -> dict (an empty value drops the token)."""
    out = {}
    for item in text.split("|"):
        item = item.strip()
        if item:
            k, v = item.split("=", 1)
            out[k.strip()] = v.strip()
    return out


# Container prefixes tried in this order (longest first).
PREFIXES = ("BN_Bip01_", "BN_Bip01 ", "Base Human ", "Bip001_", "Bip001 ", "Bip01_", "Bip01 ",
            "Preset01_", "Preset01 ", "Mutant:", "Sif:", "BN_", "NPC_", "jt_", "Bn_", "bn_", "b_")

MIXAMO = _table("""Hips=Hips|Spine=Spine|Spine1=Spine|Spine2=Spine|Neck=Neck|Head=Head|
HeadTop_End=Head End|Eye=Eye|Shoulder=Shoulder|Arm=Upper Arm|ForeArm=Forearm|Hand=Hand|
HandThumb=Thumb Finger|HandIndex=Index Finger|HandMiddle=Middle Finger|HandRing=Ring Finger|
HandPinky=Pinky Finger|UpLeg=Thigh|Leg=Shin|Foot=Foot|ToeBase=Toe|Toe_End=Toe End""")

JAPANESE = {k.lower(): v for k, v in _table("""momo=Thigh|sippo=Tail|mune=Chest|hiza=Knee|
hara=Abdomen|ashi=Foot|hiji=Elbow|koshi=Hips|kosi=Hips|te=Hand|kubi=Neck|atama=Head|ago=Jaw|
kata=Shoulder|kao=Head|o=Tail|munabire=Pectoral Fin|era=Gill|obire=Caudal Fin|
sebire=Dorsal Fin|harabire=Pelvic Fin|shiribire=Anal Fin|shippo=Tail""").items()}

VOCAB = _table("""Pelvis=Pelvis|pelv=Pelvis|Spine=Spine|Spn=Spine|Spline=Spine|Ribcage=Ribcage|
Neck=Neck|Nek=Neck|Head=Head|Scull=Skull|Skull=Skull|ScullBase=Skull Base|SkullBase=Skull Base|
HeadNub=Head End|Nub=End|Tip=End|Hips=Hips|Cog=Root|Clavicle=Shoulder|Collarbone=Shoulder|
Scapula=Scapula|UpperArm=Upper Arm|Upperarm=Upper Arm|Humerus=Upper Arm|Forearm=Forearm|
ForeArm=Forearm|LowerArm=Forearm|Lowerarm=Forearm|Radius=Forearm|Hand=Hand|Hnd=Hand|Palm=Palm|
Wrist=Wrist|Elbow=Elbow|Shoulder=Shoulder|Thigh=Thigh|Femur=Thigh|UpLeg=Thigh|UpperLeg=Thigh|
Upperleg=Thigh|Calf=Shin|Tibia=Shin|Leg=Leg|LowerLeg=Shin|Lowerleg=Shin|HorseLink=Fetlock|
LargeCannon=Cannon|Metacarpus=Metacarpus|PhalangesManus=Phalanges|PhalanxPrima=Pastern|
Foot=Foot|Ankle=Ankle|Heel=Heel|Toe=Toe|Toes=Toe|ToeBase=Toe|Ball=Toe|Hoof=Hoof|Knee=Knee|
Foreleg=Front Leg|Hindleg=Hind Leg|Finger=Finger|Thumb=Thumb Finger|Pinky=Pinky Finger|
Little=Pinky Finger|Ring=Ring Finger|Middle=Middle Finger|Index=Index Finger|Jaw=Jaw|
Tongue=Tongue|Thouge=Tongue|Tone=Tongue|tunge=Tongue|Tunge=Tongue|Ear=Ear|Eye=Eye|
Eyeball=Eyeball|EyeBall=Eyeball|Eyebrow=Eyebrow|Eyelid=Eyelid|Eyeleds=Eyelid|Mouth=Mouth|
Lip=Lip|Nose=Nose|Muzzle=Muzzle|Chin=Chin|Cheek=Cheek|Torso=Body|LegAnkle=Ankle|
Fingers=Finger|Tail=Tail|Tai=Tail|Wing=Wing|RWing=Right Wing|LWing=Left Wing|Feather=Feather|
Feeler=Antenna|Antenna=Antenna|Feelers=Barbel|Tentacle=Tentacle|Tentacles=Tentacle|Claw=Claw|
HandClaw=Hand Claw|Fang=Fang|Fangs=Fang|Mandible=Mandible|BigMandible=Large Mandible|
LowerMandible=Lower Mandible|Pincer=Pincer|pincers=Pincer|Pliers=Pincer|Piers=Pincer|
Mane=Mane|Fur=Fur|Hair=Mane|Beard=Whisker|Mascara=Whisker|Shell=Shell|Stinger=Stinger|
Horn=Horn|dorsal=Dorsal Plate|Fin=Fin|ponitail=Crest|Ponytail=Appendage|Downbody=Lower Body|
Down=Lower Body|Body=Body|Reins=Reins|Halter=Halter|Jiggle=Jiggle|TwistBone=Twist|
UpperArmTwist=Upper Arm Twist|ForearmTwist=Forearm Twist|ThighMuscle=Thigh Muscle|
NeckMuscle=Neck Muscle|Clip=Mandible|Wings=Wing|Shall=Mandible|Trajectory=Root|locator=Root|
locator2=Root|center=Center|MagicEffectsNode=Bone|Handle=Handle|IK_Chain=IK Chain|Joint=|Jnt=|
Internal=|Def=|Part=|Armature=|Mixamorig=|Character=|Rig=|Bip=|Base=|Human=|Mid=|Controller=|
Controler=|Ctrl=|Quick=|Untitled=|Pasted=|Bind=|Skeleton=|Reference=|Res=|Main=|Metacarpal=|
Proximal=|Intermediate=|Medial=|Distal=|Digit=Finger|FrontLeg=Front Leg|MiddleLeg=Middle Leg|
HindLeg=Hind Leg|Crab_pincers=Pincer|SpineR=Right Abdomen|SpineL=Left Abdomen""")

WHOLE = _table("""locator=Root|locator2=Root|EyesBlue_2=Eye|MagicEffectsNode=Bone|Handle=Handle|
IK_Chain01=IK Chain|BN_P=Belly|Hips=Hips|Spine=Spine|Head=Head|Trajectory=Root|
RightArm=Right Upper Arm|RightForeArm=Right Forearm|LeftArm=Left Upper Arm|
LeftForeArm=Left Forearm|RightLeg=Right Shin|LeftLeg=Left Shin|RightUpLeg=Right Thigh|
LeftUpLeg=Left Thigh|RightFoot=Right Foot|LeftFoot=Left Foot|RightHand=Right Hand|
LeftHand=Left Hand|Tail01=Tail|Tail02=Tail""")


def _sabrecat() -> dict:
    # One Truebones rig spells its bones Sabrecat_<Part>_<code>_; the table names them.
    rows = """_pelv=Pelvis|LeftThigh_LThi=Left Thigh|LeftCalf_LClf=Left Shin|LeftFoot_LFot=Left Foot|
LeftToe0_LT00=Left Toe|LeftToe0_LT01=Left Toe|RightThigh_RThi=Right Thigh|
RightCalf_RClf=Right Shin|RightFoot_RFot=Right Foot|RightToe0_RT00=Right Toe|
RightToe0_RT01=Right Toe|Tail0_Tal0=Tail|Tail1_Tal1=Tail|Tail2_Tal2=Tail|Spine_Spn0=Spine|
Spine_Spn1=Spine|Spine_Spn2=Spine|Spine_Spn3=Spine|Ribcage_Spn4=Ribcage|Ribcage_Spn1=Ribcage|
Neck_Nek0=Neck|Neck_Nek1=Neck|Neck_Nek2=Neck|Head__Head=Head|Head__LEye=Left Eye|
Head__RChk=Right Cheek|Head_Head__LChk=Left Cheek|HeadLeftEar_LEar=Left Ear|
Head_EyeLid_HELT=Upper Eyelid|Head__REye=Right Eye|Head_jaw=Jaw|HeadEyeLid__HELB=Lower Eyelid|
HeadRightEar_REar=Right Ear|Head_LM01=Left Mouth|Head_RM01=Right Mouth|
RightClavicle_RClv=Right Shoulder|RightUpperArm_RUar=Right Upper Arm|
RightForearm_RFar=Right Forearm|RightTwistBone_RFTB=Right Twist|RightHand_RHnd=Right Hand|
RightFinger3_RF30=Right Finger|RightFinger3_RF31=Right Finger|RightFinger2_RF20=Right Finger|
RightFinger2_RF21=Right Finger|Finger4_RF04=Right Finger|RightFinger1_RF10=Right Finger|
RightFinger1_RF11=Right Finger|RightFinger0_RF00=Right Finger|RightFinger0_RF01=Right Finger|
LeftClavicle_LClv=Left Shoulder|LeftUpperArm_LUar=Left Upper Arm|LeftForearm_LFar=Left Forearm|
LeftTwistBone_LFTB=Left Twist|LeftHand_LHnd=Left Hand|Finger4_LF04=Left Finger|
LeftFinger1_LF10=Left Finger|LeftFinger1_LF11=Left Finger|LeftFinger2_LF20=Left Finger|
LeftFinger2_LF21=Left Finger|LeftFinger3_RF30=Left Finger|LeftFinger3_RF31=Left Finger|
LeftFinger0_LF00=Left Finger|LeftFinger0_LF01=Left Finger"""
    table = {f"Sabrecat_{k}_": v for k, v in _table(rows).items()}
    table["MagicEffectsNode"] = "Bone"
    return table


SABRECAT = _sabrecat()

PIRRANA = _table("""munabireR=Right Pectoral Fin|munabireL=Left Pectoral Fin|eraR=Right Gill|
eraL=Left Gill|shippoA=Tail|shippoB=Tail|shiribire=Anal Fin|shirihireB=Anal Fin|
shiribireA=Anal Fin|obire=Caudal Fin|obireB=Caudal Fin|obireA=Caudal Fin|sebire=Dorsal Fin|
harabireR=Right Pelvic Fin|harabireL=Left Pelvic Fin""")

NPC = _table("""Pelvis=Pelvis|Ribcage=Ribcage|Spine1=Spine|Spine2=Spine|Spine3=Spine|Spine4=Spine|
Neck1=Neck|Neck2=Neck|Head=Head|Jaw=Jaw|Nose=Nose|UpperRightLip=Upper Right Lip|
UpperLeftLip=Upper Left Lip|UpperLip=Upper Lip|LowerLeftLip=Lower Left Lip|
LowerFrontLip=Lower Front Lip|LowerRightLip=Lower Right Lip|Eyebrow=Eyebrow|Leg1=Thigh|
Leg2=Shin|LegAnkle=Ankle|LegBall1=Foot|Toe=Toe|Arm1=Upper Arm|Arm2=Forearm|
ArmCollarbone=Shoulder|ArmPalm=Hand|ArmBall1=Foot|Arm1_UpperArmTwist1=Upper Arm Twist|
Arm1_UpperArmTwist2=Upper Arm Twist|Arm2_ForearmTwist1=Forearm Twist|
Arm2_ForearmTwist2=Forearm Twist|Pinky01=Pinky Finger|Pinky02=Pinky Finger|
Ring01=Ring Finger|Ring02=Ring Finger|Middle01=Middle Finger|Middle02=Middle Finger|
Thumb01=Thumb Finger|Thumb02=Thumb Finger|Index01=Index Finger|Index02=Index Finger""")

ELK = _table("""Femur=Thigh|Tibia=Shin|LargeCannon=Cannon|PhalanxPrima=Pastern|RearHoof=Rear Hoof|
FrontHoof=Front Hoof|Scapula=Scapula|Humerus=Upper Arm|Radius=Forearm|Metacarpus=Metacarpus|
PhalangesManus=Phalanges|Spine1=Spine|Spine2=Spine|Spine3=Spine|Ribcage=Ribcage|Neck1=Neck|
Neck2=Neck|Neck3=Neck|Neck4=Neck|ScullBase=Skull Base|Scull=Skull|Ear=Ear|REar=Right Ear|
LEar=Left Ear|Jaw=Jaw|UpperLip=Upper Lip|Pelvis=Pelvis|Tail1=Tail|Tail2=Tail""")


def _jt() -> dict:
    table = _table("""Cog=Root|Spine1=Spine|Spine2=Spine|Hips=Hips|Hip=Hip|Thigh=Thigh|Knee=Knee|
Ankle=Ankle|Foot=Foot|ToeMiddle=Middle Toe|ToeInner=Inner Toe|ToeOutter=Outer Toe|
ClawMiddle=Middle Claw|ClawInner=Inner Claw|ClawOutter=Outer Claw|ClawBack=Back Claw|
ClawMiddle2=Middle Claw|ClawInner2=Inner Claw|ClawOutter2=Outer Claw|ClawBack2=Back Claw|
Neck1=Neck|Neck2=Neck|Neck3=Neck|Head=Head|Jaw=Jaw|Tongue1=Tongue|Tongue2=Tongue|Eye=Eye|
EyeBall=Eyeball|Shoulder=Shoulder|Elbow=Elbow|Wrist=Wrist|WristBack=Wrist Back|
ElbowBack=Elbow Back|Clavicle=Shoulder|FingerMiddle=Middle Finger|FingerInner=Inner Finger|
FingerOutter=Outer Finger|HandClawMiddle=Middle Hand Claw|HandClawInner=Inner Hand Claw|
HandClawOutter=Outer Hand Claw|ThighMuscle=Thigh Muscle|NeckMuscle=Neck Muscle|
FrontLeg4End=Front Leg End|MiddleLeg4End=Middle Leg End|HindLeg4End=Hind Leg End|
BigMandible=Large Mandible|BigMandibleMid=Large Mandible|LowerMandible=Lower Mandible|
LowerMandibleMid=Lower Mandible|Fangs=Fang|FangsMid=Fang""")
    for i in range(1, 7):
        table[f"Tail{i}"] = "Tail"
    for i in range(1, 10):
        table[f"Tail{i:02d}"] = "Tail"
    for i in range(1, 9):
        table[f"Tail{i:02d}x"] = "Tail Twist"
    for leg, label in (("FrontLeg", "Front Leg"), ("MiddleLeg", "Middle Leg"), ("HindLeg", "Hind Leg")):
        for i in range(1, 4):
            table[f"{leg}{i}"] = label
    return table


JT = _jt()

# ----------------------------------------------------------------------------- patterns
_SIDE_TOKEN = re.compile(r"[._]([LR])(?=[._]|\d|$)")          # _L_ / .R / _L01: explicit side
_SIDE_LETTER = re.compile(r"^[LR](?:[A-Z][a-z]|[A-Z]{0,2}_[A-Za-z])")   # LThigh, LB_foot
_TRAILING = re.compile(r"[._](\d+|[LRlr]|x)$")                 # .001 / _12 / .L / .x tails
_FINGER_CODE = re.compile(r"^[Ff]inger([0-4])\d*(Nub)?$")      # 3ds Max Biped (0 = thumb)
_FINGER_SEGMENT = re.compile(r"^[Ff]inger([1-5])(Metacarpal|Proximal|Medial|Distal|Tip)\d*$")
_CODE_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_PARENS = re.compile(r"\s*\([^)]*\)")
_NAMESPACE = re.compile(r"^[A-Za-z][\w .-]*:")
_BIPED = re.compile(r"^(?:BN_)?Bip\d+(?:[-_ ]+|(?=[LR][A-Z]))")
_MIXAMO_NS = re.compile(r"^mixamorig\d*[:_]", re.IGNORECASE)
_SIDES = {"L": "Left", "l": "Left", "R": "Right", "r": "Right"}


def _vocab(token: str):
    """VOCAB lookup; an all-lower / all-upper token also tries its capitalised form."""
    for key in dict.fromkeys((token, token.capitalize())):
        if key in VOCAB:
            return VOCAB[key]
    return None


def _peel_tail(name: str) -> tuple[str, str]:
    """(side, name) after removing stacked trailing counters / side tokens (innermost side wins)."""
    side, stem = "", name
    while (m := _TRAILING.search(stem)):     # anchored at the end: drop the whole match
        side = _SIDES.get(m[1], side)
        stem = stem[:-len(m[0])]
    return side, stem


def split_side(name: str) -> tuple[str, str]:
    """("", "Left" or "Right", the rest) from the side markers a raw name may carry."""
    side, name = _peel_tail(name)
    if side:    # a mirrored bone may keep a stale leading side word: the trailing token rules
        unsided = re.sub(r"^(?:Left|Right)(?=[A-Z])|^(?:Left|Right)[_ ]|^[LR][-_]|^[lr]_", "", name)
        return side, unsided if unsided else name
    if re.match(r"^[RL][-_.]", name):
        return _SIDES[name[0]], name[2:]
    if (m := re.match(r"^([RL]) +", name)):
        return _SIDES[m.group(1)], name[m.end():]
    if (m := re.match(r"^(Left|Right)_", name, re.IGNORECASE)):
        return m.group(1).capitalize(), name[m.end():]
    if (m := re.match(r"^(Left|Right)(?=[A-Z])", name)):
        return m.group(1), name[m.end():]
    if re.match(r"[LR][A-Z]", name):
        if (m := _SIDE_TOKEN.search(name, 1)):      # an explicit token beats the leading letter
            a, b = m.span()
            unsided = (name[:a] + name[b:]).strip("._")
            return _SIDES[m[1]], unsided if unsided else name
        if _SIDE_LETTER.match(name):
            return _SIDES[name[0]], name[1:]
    if (m := re.search(r"_([LR])_(\d+)$", name)):
        return _SIDES[m.group(1)], name[:m.start()] + "_" + m.group(2)
    if (m := re.search(r"_([LR])$", name)):
        return _SIDES[m.group(1)], name[:m.start()]
    return "", name


def _words(name: str) -> str:
    """CamelCase / underscore words mapped through VOCAB (dropped tokens removed)."""
    out = []
    for token in re.split(r"(?=[A-Z])|_", name):
        if token:
            _translate(re.sub(r"\d+$", "", token), out)
    return " ".join(out)


def _translate(token: str, words: list, keep: bool = True) -> bool:
    """Appends `token`'s VOCAB word to `words` (nothing for a dropped token); an unknown token is
    kept as it is when `keep` and longer than one letter. Returns whether VOCAB knew it."""
    value = _vocab(token)
    if value is None:
        if keep and len(token) > 1:
            words.append(token)
        return False
    if value:
        words.append(value)
    return True


def _sided(side: str, label: str) -> str:
    """`label` with `side` in front, replacing a side the label already carries."""
    if not side:
        return label
    if (m := re.match(r"^(Left|Right)\b\s*", label)):
        label = label[m.end():]
    return f"{side} {label}".strip()


def _japanese(raw: str) -> str:
    side, name = split_side(raw)
    key = re.sub(r"\d+$", "", name).lower()
    if key in JAPANESE:
        return _sided(side, JAPANESE[key])
    if name in PIRRANA:
        return PIRRANA[name]
    return _sided(side, name)


def _with_table(raw: str, prefix: str, table: dict, drop_center=False, skip=()) -> str:
    stem = raw[len(prefix):]
    if drop_center:
        stem = stem.removesuffix("_C")
    side, name = split_side(stem)
    if any(s in name for s in skip):
        return ""
    label = table.get(name)
    if label is None:
        label = table.get(re.sub(r"\d+$", "", name))
    if label is None:
        label = _words(name) or name
    return _sided(side, label).strip()


def _generic(raw: str) -> str:
    name = _NAMESPACE.sub("", raw) or raw
    name = _BIPED.sub("", name)
    # The first matching rig prefix (in PREFIXES order) goes.
    name = next((name[len(p):] for p in PREFIXES if name.startswith(p)), name)
    name = re.sub(r"^_+", "", name).strip()
    if name == "":          # the name was only a prefix: keep the raw one, minus underscores
        return raw.lstrip("_").rstrip("_")
    side, name = split_side(name)
    if (m := _FINGER_SEGMENT.match(name)):
        label = _CODE_FINGERS[int(m.group(1)) - 1] + " Finger" + (" End" if m.group(2) == "Tip" else "")
        return _sided(side, label)
    if (m := _FINGER_CODE.match(name)):
        label = _CODE_FINGERS[int(m.group(1))] + " Finger" + (" End" if m.group(2) else "")
        return _sided(side, label)
    m = re.match(r"^(.+?)_?(\d+)$", name)
    base = name if m is None else m[1].rstrip("_")
    label = _vocab(base)
    if label is not None:
        return "Bone" if label in ("", "Bone") else _sided(side, label)
    words = []
    for part in (p for p in base.split("_") if p):
        if part in _SIDES:      # a lone L/R fills a side only when no stronger marker gave one
            side = side or _SIDES[part]
            continue
        stem = re.sub(r"\d+$", "", part)
        if _translate(stem, words, keep=False):
            continue
        for sub in (t for t in re.split(r"(?=[A-Z])", stem) if t):
            _translate(sub, words)
    label = " ".join(words)
    if label in ("", "Bone"):
        return "Bone"
    return _sided(side, label).strip() or raw


# Rig families recognised by a name prefix, each with its own label table.
_PREFIX_TABLES = (("NPC_", NPC, {"skip": ("Jiggle",)}), ("Elk", ELK, {}),
                  ("jt_", JT, {"drop_center": True}))


def _dispatch(raw: str) -> str:
    if raw.strip() == "":
        return raw
    raw = _PARENS.sub("", raw).strip() or raw
    if re.match(r"^Bone\d+$", raw):
        return "Bone"
    if re.match(r"^_?\d+$", raw.strip("_")):
        return raw
    if (m := _MIXAMO_NS.match(raw)):
        return _with_table(raw, m.group(0), MIXAMO)
    if raw in WHOLE:
        return WHOLE[raw]
    if raw in SABRECAT:
        return SABRECAT[raw]
    if raw.startswith("Sabrecat"):      # unlisted Sabrecat bones keep their raw name
        return raw
    for prefix, table, options in _PREFIX_TABLES:
        if raw.startswith(prefix):
            return _with_table(raw, prefix, table, **options)
    key = re.sub(r"\d+$", "", re.sub(r"^[RL]_", "", raw).lower())
    if key in JAPANESE:
        return _japanese(raw)
    return _generic(raw)


_FINGERS = "Thumb|Index|Middle|Ring|Pinky"
# Final rewrites, applied in order (pattern, replacement).
_TIDY = [(re.compile(p), r) for p, r in (
    (r"\s+\d+$", ""), (r"(\w)\d+\s+End", r"\1 End"),
    (rf"\bHand ({_FINGERS}) Finger\b", r"\1 Finger"), (rf"\b({_FINGERS}) Finger Finger\b", r"\1 Finger"),
    (rf"\bFinger ({_FINGERS}) Finger\b", r"\1 Finger"), (r"\b(?:Up|Upper) Leg$", "Thigh"),
    (r"\bLower Leg$", "Shin"), (r"\b(?:Lower|Fore) Arm$", "Forearm"), (r"\bToe Base$", "Toe"),
    (r"^(?!Left |Right )(.+) (Left|Right)$", r"\2 \1"), (r"^Head Top End$", "Head End"))]
_TIDY_PARTS = [(re.compile(p), r) for p, r in (
    (r"^Spine ?\d* ?Tail$", "Tail"), (r"^Head ?\d* ?Jaw$", "Jaw"), (r"^Head ?\d* ?Eyelid$", "Eyelid"),
    (r"^Head Muzzle$", "Muzzle"), (r"^Head Jaw End$", "Jaw End"), (r"^Head Brain$", "Head"),
    (r"Bip \d+ ", ""), (r"^(\w+) \1$", r"\1"))]


def _tidy(name: str) -> str:
    name = re.sub(r"\s+", " ", name).strip().rstrip("._ ")
    for pattern, repl in _TIDY:
        name = pattern.sub(repl, name)
    name = name.replace(". ", " ")
    for pattern, repl in _TIDY_PARTS:
        name = pattern.sub(repl, name)
    if name.startswith("Xtra"):
        name = "Bone"
    name = re.sub(r"Ponytail\d*.*", "Appendage", name)
    name = " ".join(w.capitalize() if w[0].islower() and len(w) > 1 else w for w in name.split())
    name = re.sub(r"^Spine (Left|Right) Wing$", r"\1 Wing", name)
    name = re.sub(r"\s+\d+$", "", name)
    return name or "Bone"


def clean_name(raw: str) -> str:
    """The official cleaned label of one raw joint name."""
    return _tidy(_dispatch(str(raw)))


def clean_names(raws: Sequence[str]) -> list[str]:
    return [clean_name(r) for r in raws]
