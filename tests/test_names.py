"""Joint-name standardisation and facing-pair rules (paper appendix; unimate_jax.names)."""
import random
import re

import pytest

from unimate_jax import names
from unimate_jax.errors import UnimateError
from unimate_jax.names import (BONE_INDEX, PRIORITY, VOCABULARY, FacingPair, JointNameError,
                               facing_pair, name_index, standardize)

from conftest import CHICKEN_BVH as CHICKEN  # bundled with the package: no ../shared needed

# Every example of the standardisation prompt (EXAMPLES, OBJAVERSE, the rules' inline examples,
# ALIASES & TYPOS, rule 9), composed labels, and Truebones chicken names.
STANDARDIZE_CASES = [
 # EXAMPLES
 ("mixamorig:LeftUpLeg", "Left Thigh"),
 ("Mutant:RightHandThumb1", "Right Thumb Finger"),
 ("Sif:calf_twist_01_r", "Right Shin Twist"),
 ("index_01_l", "Left Index Finger"),
 ("Bip01_L_Thigh", "Left Thigh"),
 ("BN_Bip01_R_Forearm_03", "Right Forearm"),
 ("NPC_L_Finger02", "Left Finger"),
 ("Elk_RearHoof_L", "Left Rear Hoof"),
 ("jt_FrontLeg1_R_C", "Right Front Leg"),
 ("Lt_Thumb1_jt", "Left Thumb Finger"),
 ("R_toeBase_jnt", "Right Toe"),
 ("Eye.R.001", "Right Eye"),
 ("mixamorig:LeftShoulder.R", "Right Shoulder"),
 ("LeftHandIndex1", "Left Index Finger"),
 ("mixamorig:RightLeg", "Right Shin"),
 ("LeftFinger2Distal", "Left Index Finger"),
 ("BN_Spline_03", "Spine"),
 ("Bone.001", "Bone"),
 ("F_R_Shoulder", "Right Front Shoulder"),
 ("B_L_Foot", "Left Back Foot"),
 ("Topjaw", "Upper Jaw"),
 ("momoR", "Right Thigh"),
 ("munabireL", "Left Pectoral Fin"),
 ("joint12", "Bone"), ("Xtra01", "Bone"), ("meshok", "Bone"),
 # OBJAVERSE
 ("mixamorig:LeftUpLeg_056", "Left Thigh"),
 ("mixamorig:LeftHandThumb1_012", "Left Thumb Finger"),
 ("QuickRigCharacter_LeftForeArm_014", "Left Forearm"),
 ("Bip001 L UpperArm_07", "Left Upper Arm"),
 ("Bip001 L Finger01_011", "Left Thumb Finger"),
 ("Bip001 R Finger21_036", "Right Middle Finger"),
 ("Bip001 R Toe0_054", "Right Toe"),
 ("UpArm.R_010_15", "Right Upper Arm"),
 ("LowLeg.L_038_39", "Left Shin"),
 ("Hip_01_41", "Pelvis"),
 ("Index.R.001_013_6", "Right Index Finger"),
 ("Rt_Eyelid_jt_08", "Right Eyelid"),
 ("Skeleton_Root_02", "Root"),
 ("joint1_2", "Bone"), ("Bone.001_01", "Bone"),
 # examples embedded in the rules
 ("Spine", "Spine"), ("Spine1", "Spine"), ("Spine_02", "Spine"), ("Spine.003", "Spine"),
 ("Thumb1", "Thumb Finger"), ("Thumb2", "Thumb Finger"), ("Thumb3", "Thumb Finger"),
 ("Head_1_016", "Head"), ("Spine_1_013", "Spine"),
 ("spine_01.x", "Spine"), ("Hand_L(mirrored)", "Left Hand"), ("(mirrored)Neck", "Neck"),
 ("Mixamorig1:Hips", "Hips"), ("mixamorig_Neck", "Neck"), ("MixamorigSpine", "Spine"),
 ("CharacterHead", "Head"), ("Rig_Jaw", "Jaw"),
 ("rp_karl_animated_006_warmingUp_spine_01", "Spine"),
 ("CMan0205-M4-CS_Hips L Finger0", "Left Thumb Finger"),
 ("Bip01_Spine", "Spine"), ("Bip002 Neck", "Neck"), ("Bip01-Head", "Head"),
 ("Bip001LFinger0", "Left Thumb Finger"), ("Sabrecat_Neck", "Neck"), ("Bind_Hips", "Hips"),
 ("DEF-spine.003", "Spine"), ("def_neck", "Neck"), ("Root_Pelvis", "Pelvis"), ("Bn_Jaw", "Jaw"),
 ("Neck_jnt", "Neck"), ("Neck_jt", "Neck"), ("Neck_Jt", "Neck"), ("Neck_JNT", "Neck"),
 ("Neck_joint", "Neck"), ("Neck_bone", "Neck"), ("Neck_bn", "Neck"), ("Spine_C", "Spine"),
 ("L_Hand", "Left Hand"), ("R_Hand", "Right Hand"), ("Lt_Hand", "Left Hand"), ("Rt_Hand", "Right Hand"),
 ("Left_Hand", "Left Hand"), ("Right_Hand", "Right Hand"), ("LeftHand", "Left Hand"),
 ("RightArm", "Right Arm"), ("LArm", "Left Arm"), ("RHand", "Right Hand"), ("Ribcage", "Ribcage"),
 ("Bip001 L UpperArm", "Left Upper Arm"), ("Bip001 R Thigh", "Right Thigh"),
 ("Hand_L", "Left Hand"), ("Hand_R", "Right Hand"), ("hand_l", "Left Hand"), ("hand_r", "Right Hand"),
 ("Hand.L", "Left Hand"), ("Hand.R", "Right Hand"),
 ("r_toe.L", "Left Toe"),
 ("pelvis", "Pelvis"), ("neck_01", "Neck"), ("head", "Head"), ("jaw", "Jaw"), ("eye_l", "Left Eye"),
 ("clavicle_l", "Left Shoulder"), ("Collar_R", "Right Shoulder"),
 ("upperarm_l", "Left Upper Arm"), ("LowerArm_R", "Right Forearm"), ("LowArm.L", "Left Forearm"),
 ("RightForeArm", "Right Forearm"), ("thigh_r", "Right Thigh"), ("calf_l", "Left Shin"),
 ("lowleg_l", "Left Shin"), ("lowerleg_r", "Right Shin"), ("upperleg_l", "Left Thigh"),
 ("toes_l", "Left Toe"), ("foot_r", "Right Foot"), ("toebase_l", "Left Toe"), ("Toe0_R", "Right Toe"),
 ("ball_l", "Left Toe"), ("eyelid_r", "Right Eyelid"),
 ("middle_02_r", "Right Middle Finger"), ("ring_03_l", "Left Ring Finger"),
 ("pinky_01_l", "Left Pinky Finger"), ("thumb_01_r", "Right Thumb Finger"),
 ("upperarm_twist_01_l", "Left Upper Arm Twist"), ("thigh_twist_01_r", "Right Thigh Twist"),
 ("lowerarm_twist_01_l", "Left Forearm Twist"),
 ("Bip001 L Finger0", "Left Thumb Finger"), ("Bip001 R Finger21", "Right Middle Finger"),
 ("Bip001 R Toe0", "Right Toe"), ("Bip001 L Finger1", "Left Index Finger"),
 ("Bip001 L Finger32", "Left Ring Finger"), ("Bip001 L Finger4", "Left Pinky Finger"),
 ("LeftFinger1Metacarpal", "Left Thumb Finger"), ("LeftFinger5Proximal", "Left Pinky Finger"),
 ("RightFinger3Medial", "Right Middle Finger"), ("LeftFinger2Tip", "Left Index Finger End"),
 ("IndexDistal", "Index Finger"), ("thumb_proximal_l", "Left Thumb Finger"),
 ("RingIntermediate", "Ring Finger"),
 ("HeadTop_End", "Head End"), ("LeftToe_End", "Left Toe End"), ("Tail_Nub", "Tail End"),
 ("Hair01", "Mane"), ("Mane_02", "Mane"), ("Ponytail1", "Appendage"), ("Cape_03", "Appendage"),
 ("Cloth_L", "Left Appendage"), ("Skirt_Front", "Appendage"),
 ("Bone", "Bone"), ("joint", "Bone"), ("Xtra_Hand_Prop", "Hand"), ("MagicEffectsNode", "Bone"),
 ("Capuche", "Bone"), ("_00", "_00"), ("12", "12"), ("_7", "_7"),
 # rule 9
 ("hizaL", "Left Knee"), ("ashiR", "Right Foot"), ("hijiL", "Left Elbow"), ("teR", "Right Hand"),
 ("kataL", "Left Shoulder"), ("mune", "Chest"), ("hara", "Abdomen"), ("koshi", "Hips"), ("kosi", "Hips"),
 ("kubi", "Neck"), ("atama", "Head"), ("kao", "Head"), ("ago", "Jaw"),
 ("sippo1", "Tail"), ("shippo2", "Tail"), ("o1", "Tail"),
 ("harabireR", "Right Pelvic Fin"), ("sebire", "Dorsal Fin"), ("obire", "Caudal Fin"),
 ("shiribire", "Anal Fin"), ("eraL", "Left Gill"),
 # ALIASES & TYPOS
 ("Spline2", "Spine"), ("Scull", "Skull"), ("Nek", "Neck"), ("Tai_03", "Tail"), ("Tone", "Tongue"),
 ("Thouge1", "Tongue"), ("Tunge", "Tongue"), ("Eyeleds_L", "Left Eyelid"),
 ("Bip01_R_HorseLink", "Right Fetlock"), ("LargeCannon_L", "Left Cannon"),
 ("PhalanxPrima_R", "Right Pastern"), ("PhalangesManus_L", "Left Phalanges"),
 ("Foreleg_L", "Left Front Leg"), ("Hindleg_R", "Right Hind Leg"), ("Digit1_L", "Left Finger"),
 ("Hair", "Mane"), ("Little_01_r", "Right Pinky Finger"), ("locator", "Root"),
 ("Trajectory", "Root"), ("Cog", "Root"), ("COG", "Root"), ("Clavicle_R", "Right Shoulder"),
 ("Collarbone_L", "Left Shoulder"), ("Clip_L", "Left Mandible"), ("Shall_R", "Right Mandible"),
 ("Pliers_L", "Left Pincer"), ("Piers_R", "Right Pincer"), ("Feeler_L", "Left Antenna"),
 ("Feelers_R", "Right Barbel"), ("ponitail", "Crest"),
 # composed labels
 ("InnerToe_L", "Left Inner Toe"), ("Outer_Claw_R", "Right Outer Claw"),
 ("MiddleToe_L", "Left Middle Toe"), ("Upper_Eyelid_L", "Left Upper Eyelid"),
 ("LowerLip", "Lower Lip"), ("UpperLip_R", "Upper Right Lip"), ("Wrist_Back_L", "Left Wrist Back"),
 ("FrontLeg_End_R", "Right Front Leg End"), ("HindLegEnd_L", "Left Hind Leg End"),
 ("F_L_Paw", "Left Front Paw"), ("B_R_Paw", "Right Back Paw"), ("Tail_Twist_02", "Tail Twist"),
 ("SkullBase", "Skull Base"), ("HandClaw_L", "Left Hand Claw"), ("IK_Chain", "IK Chain"),
 ("NeckMuscle", "Neck Muscle"), ("DorsalPlate_03", "Dorsal Plate"), ("PectoralFin_L", "Left Pectoral Fin"),
 ("BackHip_R", "Right Back Hip"), ("FrontShoulder_L", "Left Front Shoulder"),
 ("MiddleLeg1_R", "Right Middle Leg"), ("Head", "Head"),
 # truebones chicken
 ("Hips", "Hips"), ("Bip01_Pelvis", "Pelvis"), ("BN_Tail_01", "Tail"), ("Bip01_R_Thigh", "Right Thigh"),
 ("Bip01_R_Calf", "Right Shin"), ("Bip01_L_HorseLink", "Left Fetlock"), ("Bip01_R_Foot", "Right Foot"),
 ("Bip01_R_Toe3", "Right Toe"), ("Bip01_R_Toe3Nub", "Right Toe End"), ("Bip01_L_Toe0Nub", "Left Toe End"),
 ("Bip01_Spine1", "Spine"), ("BN_Finger_R_01", "Right Finger"), ("BN_Finger_L_02", "Left Finger"),
 ("Bip01_Neck2", "Neck"), ("Bip01_Head", "Head"), ("BN_Mouth_01", "Mouth"), ("Bip01_HeadNub", "Head End"),
]


@pytest.mark.parametrize("raw,expected", STANDARDIZE_CASES)
def test_standardize_examples(raw, expected):
    assert standardize([raw]) == [expected]


def test_labels_are_clean_title_case_and_in_vocabulary():
    """Rules 1 and 10: no digit, '_' or '.' (except digit-only pass-through); every word is
    capitalised; every label's base term resolves to a vocabulary entry, not the Bone fallback."""
    for raw, _ in STANDARDIZE_CASES:
        (label,) = standardize([raw])
        if re.fullmatch(r"_?\d+", raw):
            assert label == raw
            assert name_index(label) == BONE_INDEX
            continue
        assert not re.search(r"[\d_.]", label), (raw, label)
        assert label == " ".join(label.split()), (raw, label)
        assert all(w[0].isupper() for w in label.split()), (raw, label)
        if label != "Bone":
            assert name_index(label) != BONE_INDEX, (raw, label)


def test_batch_example_keeps_duplicates_and_order():
    raw = ["Spine", "Spine1", "Spine2", "Spine3", "Neck", "Tail_01", "Tail_02", "Tail_03"]
    assert standardize(raw) == ["Spine", "Spine", "Spine", "Spine", "Neck", "Tail", "Tail", "Tail"]
    assert standardize(raw[::-1]) == standardize(raw)[::-1]
    assert standardize(tuple(raw)) == standardize(raw)


def test_mixamo_chain_context_makes_leg_a_shin():
    # No namespace: the rig-level UpLeg -> Leg -> Foot chain decides.
    assert standardize(["LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg_033", "RightLeg_034"]) == [
        "Left Thigh", "Left Shin", "Left Foot", "Right Thigh", "Right Shin"]
    # Without an UpLeg (or a mixamo namespace) a leg stays a leg, even next to a thigh.
    assert standardize(["Leg_L", "Foot_L", "Thigh_R", "Leg_R"]) == [
        "Left Leg", "Left Foot", "Right Thigh", "Right Leg"]
    # Quadruped markers are never shins.
    assert standardize(["LeftUpLeg", "F_L_Leg"]) == ["Left Thigh", "Left Front Leg"]


def test_biped_finger_codes_only_for_biped_names():
    # Rule 6b needs Biped evidence; the NPC_ example keeps the code as a chain index.
    assert standardize(["Bip01_L_Finger02", "NPC_L_Finger02", "Bip01 R Finger12", "L_Finger12"]) == [
        "Left Thumb Finger", "Left Finger", "Right Index Finger", "Left Finger"]
    # Rule 6c (segment word) is 1-based even inside a Biped rig.
    assert standardize(["Bip01_LeftFinger1Metacarpal"]) == ["Left Thumb Finger"]


def test_side_precedence_trailing_suffix_wins():
    assert standardize(["LeftHand_R", "Right_Foot.L", "L_R_Ear"]) == [
        "Right Hand", "Left Foot", "Right Ear"]


def test_chicken_rig_names():
    raw = [l.split()[1] for l in CHICKEN.read_text().splitlines() if re.match(r"\s*(ROOT|JOINT)\s", l)]
    assert len(raw) == 41
    std = standardize(raw)
    m = dict(zip(raw, std))
    assert m["Bip01_R_HorseLink"] == "Right Fetlock"
    assert m["Bip01_L_Toe3Nub"] == "Left Toe End"
    assert m["Bip01_HeadNub"] == "Head End"
    assert m["BN_Mouth_01"] == "Mouth"
    assert m["BN_Tail_03"] == "Tail"
    assert m["Bip01_L_Calf"] == "Left Shin"
    assert all(name_index(s) != BONE_INDEX for s in std)
    assert sum(s.startswith("Right ") for s in std) == sum(s.startswith("Left ") for s in std) == 14


@pytest.mark.parametrize("bad", [[], "Hips", ["Hips", 3], [None], b"Hips"])
def test_standardize_rejects_bad_input(bad):
    with pytest.raises(JointNameError) as e:
        standardize(bad)
    assert isinstance(e.value, UnimateError)
    assert "\n" not in str(e.value)


def test_standardize_large_rig_with_stacked_indices():
    raw = [f"Bip01_R_Thigh{i}_Part{i}x_{i:03d}" for i in range(200)]
    names._standardize_one.cache_clear()
    assert standardize(raw) == ["Right Thigh"] * 200


# ---------------------------------------------------------------------------------------------
# Vocabulary and name index.

def test_vocabulary_order_and_uniqueness():
    assert len(VOCABULARY) == len(set(VOCABULARY)) == 119
    assert VOCABULARY[:3] == ("Pelvis", "Hips", "Spine")
    assert VOCABULARY[-1] == "Bone"
    i = VOCABULARY.index
    assert i("Center") < i("Shoulder") < i("Palm") < i("Thigh") < i("Pastern") < i("Finger")
    assert i("Cheek") < i("Tail") < i("Appendage") < i("Fin") < i("Gill") < i("Mane")
    assert i("Halter") < i("Front Leg") < i("Back Hip") < i("Twist") < i("IK Chain") < i("Bone")


def test_name_index_of_vocabulary_terms_is_their_position():
    assert [name_index(v) for v in VOCABULARY] == list(range(len(VOCABULARY)))


@pytest.mark.parametrize("label,base", [
    ("Left Upper Arm", "Upper Arm"), ("Right Front Shoulder", "Front Shoulder"),
    ("Left Back Foot", "Foot"), ("Right Toe End", "Toe"), ("Head End", "Head End"),
    ("Left Thumb Finger End", "Thumb Finger"), ("Left Wrist Back", "Wrist"),
    ("Upper Right Lip", "Upper Lip"), ("Left Inner Toe", "Toe"), ("Neck Twist", "Twist"),
    ("Right Shin Twist", "Shin Twist"), ("Left Rear Hoof", "Rear Hoof"),
    ("Right Front Leg End", "Front Leg"), ("Left Middle Claw", "Claw"),
    ("Left Upper Eyelid", "Eyelid"), ("Tail", "Tail"),
])
def test_name_index_strips_modifiers(label, base):
    assert name_index(label) == VOCABULARY.index(base)


@pytest.mark.parametrize("label", ["12", "_00", "Gizmo", "Left Gizmo", "", "Left", "End"])
def test_name_index_unknown_is_bone(label):
    assert name_index(label) == BONE_INDEX


# ---------------------------------------------------------------------------------------------
# Facing pair (STEPS 1-4, invariants I1-I6, worked examples Ex1-Ex6).

def _suffix(clean):
    return re.sub(r" \d+$", "", clean.split(" ", 1)[1]).lower()


def check_invariants(pair, std, raw):
    assert isinstance(pair, FacingPair)
    if pair.source == "empty":
        assert pair.right is None and pair.left is None and not pair.body_axis
        return
    r, l = pair.right, pair.left
    assert 0 <= r < len(raw) and 0 <= l < len(raw)
    assert raw[r] != raw[l]  # I1 (I2 holds by construction: indices into the input rows)
    assert pair.body_axis == (pair.source == "body_axis")  # I4
    assert pair.source == pair.source.lower() and "  " not in pair.source  # I5
    if pair.body_axis:  # I3 for rule B: head in r, tail in l
        assert re.sub(r" \d+$", "", std[r]).lower() in names.HEAD_NAMES
        assert re.sub(r" \d+$", "", std[l]).lower() in names.TAIL_NAMES
    else:  # I3 and I6
        assert std[r].startswith("Right ") and std[l].startswith("Left ")
        assert _suffix(std[r]) == _suffix(std[l]) == pair.source


def rig(raw):
    std = standardize(raw)
    pair = facing_pair(std, raw)
    check_invariants(pair, std, raw)
    return pair, std


MIXAMO = ["mixamorig:Hips_001", "mixamorig:Spine_002", "mixamorig:Neck_003", "mixamorig:Head_004",
          "mixamorig:LeftShoulder_010", "mixamorig:LeftArm_011", "mixamorig:LeftHand_012",
          "mixamorig:RightShoulder_020", "mixamorig:RightArm_021", "mixamorig:RightHand_022",
          "mixamorig:LeftUpLeg_056", "mixamorig:LeftLeg_057", "mixamorig:LeftFoot_058",
          "mixamorig:RightUpLeg_056", "mixamorig:RightLeg_060", "mixamorig:RightFoot_061"]


def test_ex1_mixamo_humanoid_picks_thighs():
    pair, std = rig(MIXAMO)
    assert (MIXAMO[pair.right], MIXAMO[pair.left]) == ("mixamorig:RightUpLeg_056", "mixamorig:LeftUpLeg_056")
    assert (std[pair.right], std[pair.left]) == ("Right Thigh", "Left Thigh")
    assert pair.source == "thigh" and not pair.body_axis


def test_ex2_quadruped_front_shoulder_beats_back_hip():
    raw = ["Root_001", "Spine_002", "B_R_Hip_003", "B_L_Hip_004", "F_R_Shoulder_012",
           "F_L_Shoulder_012", "Head_020", "Tail_021"]
    pair, std = rig(raw)
    assert std[4:6] == ["Right Front Shoulder", "Left Front Shoulder"]
    assert std[2:4] == ["Right Back Hip", "Left Back Hip"]
    assert pair == FacingPair(4, 5, "front shoulder", False)


def test_ex3_scorpion_digit_signature_tier1():
    raw = ["Bip01", "Bip01_Pelvis", "Bip01_R_Thigh_1", "Bip01_R_Thigh_2", "Bip01_R_Thigh_4",
           "Bip01_L_Thigh_2", "Bip01_L_Thigh_4", "Bip01_L_Thigh_1", "BN_Tail_01"]
    pair, _ = rig(raw)
    # Not R_ROWS[0]/L_ROWS[0] (which would pair _1 with _2): signatures (1, 1) on both sides.
    assert (raw[pair.right], raw[pair.left]) == ("Bip01_R_Thigh_1", "Bip01_L_Thigh_1")
    assert pair.source == "thigh"


def test_step2c_tier2_drops_the_objaverse_global_index():
    raw = ["Bip01_R_Thigh_1_053", "Bip01_R_Thigh_2_055", "Bip01_L_Thigh_2_056", "Bip01_L_Thigh_1_054"]
    pair, _ = rig(raw)
    assert (raw[pair.right], raw[pair.left]) == ("Bip01_R_Thigh_1_053", "Bip01_L_Thigh_1_054")


def test_step2c_no_signature_match_takes_first_rows():
    raw = ["Leg_R_a", "Leg_R_b", "Leg_L_c", "Leg_L_d"]  # no digits at all
    pair, _ = rig(raw)
    assert pair == FacingPair(0, 2, "leg", False)
    raw = ["Bip01_R_Thigh_7_01", "Bip01_R_Thigh_8_02", "Bip01_L_Thigh_5_03", "Bip01_L_Thigh_6_04"]
    pair, _ = rig(raw)
    assert pair == FacingPair(0, 2, "thigh", False)


def test_ex4_overlap_wins_over_head_and_tail():
    raw = ["Hips_001", "Tongue_010", "Tail_020", "RightUpLeg_033", "LeftUpLeg_028"]
    pair, std = rig(raw)
    assert std[1:3] == ["Tongue", "Tail"]
    assert pair == FacingPair(3, 4, "thigh", False)


def test_ex5_snake_body_axis_uses_last_head_and_last_tail():
    raw = ["Root", "Head", "Jaw", "Spine_01", "Spine_02"] + [f"Tail_{i:02d}" for i in range(1, 31)]
    pair, std = rig(raw)
    assert pair == FacingPair(2, len(raw) - 1, "body_axis", True)  # Jaw is the last HEAD row
    assert raw[pair.left] == "Tail_30"
    pair, _ = rig(["Head", "Spine", "Tail_30"])
    assert pair == FacingPair(0, 2, "body_axis", True)


def test_ex6_props_and_lone_sides_are_empty():
    assert rig(["Root", "Bone.001", "Handle", "Right_Eye"])[0] == FacingPair(None, None, "empty", False)
    assert rig(["joint1", "joint2"])[0] == FacingPair(None, None, "empty", False)
    # A head without a tail (or a tail without a head) is no body axis either.
    assert rig(["Head", "Right Eye", "Left Ear"])[0].source == "empty"
    assert rig(["Tail_01", "Tail_02"])[0].source == "empty"


def test_priority_order_is_literal():
    # 'shoulder' comes before 'front shoulder' ...
    std = ["Right Front Shoulder", "Left Front Shoulder", "Right Shoulder", "Left Shoulder"]
    assert facing_pair(std, std) == FacingPair(2, 3, "shoulder", False)
    # ... while 'front leg' comes before 'leg'.
    std = ["Right Leg", "Left Leg", "Right Front Leg", "Left Front Leg"]
    assert facing_pair(std, std) == FacingPair(2, 3, "front leg", False)
    # Lower-priority parts lose even when listed first.
    std = ["Right Eye", "Left Eye", "Right Hand", "Left Hand", "Right Upper Arm", "Left Upper Arm"]
    assert facing_pair(std).source == "upper arm"


def test_alphabetical_fallback_and_trailing_number_stripping():
    std = ["Right Reins", "Left Reins", "Right Halter", "Left Halter"]  # neither is in PRIORITY
    assert facing_pair(std) == FacingPair(2, 3, "halter", False)
    std = ["Right Thigh 1", "Left Thigh 2", "Right Arm"]  # trailing ' N' ignored; Arm unmatched
    assert facing_pair(std) == FacingPair(0, 1, "thigh", False)
    assert facing_pair(["Head 2", "Tail 7"]) == FacingPair(0, 1, "body_axis", True)
    assert facing_pair(["Tail Twist", "Skull Base"]) == FacingPair(1, 0, "body_axis", True)


def test_chicken_rig_pairs_the_thighs():
    raw = [l.split()[1] for l in CHICKEN.read_text().splitlines() if re.match(r"\s*(ROOT|JOINT)\s", l)]
    pair, _ = rig(raw)
    assert (raw[pair.right], raw[pair.left]) == ("Bip01_R_Thigh", "Bip01_L_Thigh")
    assert pair.source == "thigh"


def test_random_rigs_satisfy_invariants_and_pick_the_best_part():
    pool = (["Right " + v for v in VOCABULARY[:-1]] + ["Left " + v for v in VOCABULARY[:-1]]
            + ["Head", "Jaw", "Tail", "Tail Twist", "Spine", "Bone", "12"])
    rng = random.Random(0)
    rank = {p: i for i, p in enumerate(PRIORITY)}
    for _ in range(300):
        std = rng.sample(pool, rng.randint(1, 12))
        raw = [f"{s.replace(' ', '_')}_{rng.randint(0, 9)}" for s in std]
        pair = facing_pair(std, raw)
        check_invariants(pair, std, raw)
        r = {s[6:].lower() for s in std if s.startswith("Right ")}
        l = {s[5:].lower() for s in std if s.startswith("Left ")}
        overlap = r & l
        if overlap:
            ranked = [s for s in overlap if s in rank]
            best = min(ranked, key=rank.get) if ranked else min(overlap)
            assert pair.source == best
        else:
            assert pair.source in ("body_axis", "empty")


def test_facing_pair_rejects_bad_input():
    with pytest.raises(JointNameError, match="2 standardised names but 1 raw"):
        facing_pair(["Right Thigh", "Left Thigh"], ["a"])
    with pytest.raises(JointNameError, match="joint name 1"):
        facing_pair(["Right Thigh", 5])
    assert facing_pair([]) == FacingPair(None, None, "empty", False)
