"""Evaluation metrics: foot contact (Skate / Slide), kinetic features, Fréchet distance, diversity."""
import numpy as np
import pytest

from unimate_jax.errors import UnimateError
from unimate_jax.metrics import (DiversityError, FidError, FootContactError, KineticError, contact_joints,
                              diversity, fid, foot_contact_metrics, frechet_distance,
                              frechet_distance_from_stats, kinetic_features, mean_foot_contact,
                              per_skeleton_fid, rest_root_height, skating_ratio, sliding_distance)
from unimate_jax.metrics.foot_contact import FootContactMetrics
from unimate_jax.names import standardize


# ------------------------------------------------------------------------------ contact joints
def test_contact_joints_are_the_distal_most_contact_named_joint_of_each_chain():
    raw = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg",
           "RightFoot", "Spine", "Head", "L_Eyeball", "FrontPaw_L", "PawClaw_L"]
    parents = [0, 0, 1, 2, 3, 0, 5, 6, 0, 8, 9, 8, 11]
    names = standardize(raw)
    # Left leg: the Toe under the Foot; right leg: its Foot (no toe); the paw chain: the claw is
    # not a contact word, so the Paw; 'Eyeball' is not a 'ball'.
    assert contact_joints(names, parents) == (4, 7, 11)


def test_contact_joints_of_legless_rigs_are_empty_and_names_must_match():
    assert contact_joints(["Spine", "Spine", "Tail", "Head"], [0, 0, 0, 1]) == ()
    with pytest.raises(FootContactError):
        contact_joints(["Hips"], [0, 0])


def test_rest_root_height_skips_a_ground_level_root():
    rest = np.array([[0, 0.0, 0], [0, 1.0, 0], [0.2, 0.1, 0], [0.2, 0.0, 0]])
    assert rest_root_height(rest) == pytest.approx(1.0)  # the 'Root' on the floor defers to the pelvis
    rest[0, 1] = 2.0
    assert rest_root_height(rest) == pytest.approx(2.0)
    assert rest_root_height(np.zeros((3, 3))) == 0.0


# ------------------------------------------------------------------------------ Skate / Slide
def _foot_track(steps, heights, root_height=1.0):
    """(T, 2, 3) positions: a root at `root_height` and a foot with the given per-step x moves."""
    t = len(steps) + 1
    pos = np.zeros((t, 2, 3))
    pos[:, 0, 1] = root_height
    pos[1:, 1, 0] = np.cumsum(steps)
    pos[:, 1, 1] = heights
    return pos


def test_skating_ratio_and_sliding_distance_of_a_known_track():
    # 40 planted steps: 10 skate (0.05 > 0.025 L), 30 creep (0.01); then 10 airborne steps that
    # move fast but are above 0.05 L and must not count.
    steps = np.r_[np.full(10, 0.05), np.full(30, 0.01), np.full(10, 0.5)]
    heights = np.r_[np.zeros(41), np.full(10, 0.3)]
    pos = _foot_track(steps, heights)
    m = foot_contact_metrics(pos, [1], 1.0)
    assert m.near_ground == 40
    assert m.skate == pytest.approx(0.25)
    assert m.slide == pytest.approx((10 * 0.05 + 30 * 0.01) / 40)  # weight 2 - 2^0 = 1 on the ground
    # Units: the same clip at 100x the size (and L) gives the same numbers.
    assert skating_ratio(pos * 100, [1], 100.0) == pytest.approx(0.25)
    assert sliding_distance(pos * 100, [1], 100.0) == pytest.approx(m.slide)
    # Frame rate: the same motion sampled at 60 FPS (half the step per frame) is the same motion.
    fine = _foot_track(np.repeat(steps / 2, 2), np.r_[0.0, np.repeat(heights[1:], 2)])
    assert skating_ratio(fine, [1], 1.0, fps=60.0) == pytest.approx(0.25)


def test_sliding_distance_weights_by_height_and_ground_offset():
    steps = np.full(20, 0.02)  # below the skate threshold: no skating, but sliding
    pos = _foot_track(steps, np.full(21, 0.025 + 3.0))  # half the height threshold above a raised ground
    m = foot_contact_metrics(pos, [1], 1.0, ground=3.0)
    assert m.skate == 0.0
    assert m.slide == pytest.approx(0.02 * (2 - 2 ** 0.5))  # MANN weight at h = delta_h / 2
    air = foot_contact_metrics(_foot_track(steps, np.full(21, 1.0)), [1], 1.0)
    assert air.near_ground == 0 and np.isnan(air.skate) and np.isnan(air.slide)
    mean = mean_foot_contact([m, air, FootContactMetrics(0.5, 0.1, 10)])
    assert mean.skate == pytest.approx(0.25) and mean.slide == pytest.approx((m.slide + 0.1) / 2)


def test_foot_contact_errors():
    pos = _foot_track(np.full(4, 0.01), np.zeros(5))
    for bad in (dict(positions=pos[:1]), dict(positions=np.where(pos > 0, np.nan, pos)),
                dict(contact=[5]), dict(root_height=0.0)):
        kw = dict(positions=pos, contact=[1], root_height=1.0) | bad
        with pytest.raises(FootContactError) as e:
            foot_contact_metrics(kw["positions"], kw["contact"], kw["root_height"])
        assert isinstance(e.value, UnimateError) and isinstance(e.value, ValueError)


# ------------------------------------------------------------------------------ kinetic features
def _bailando_reference(pos, fps, window=2):
    """Loop-for-loop Bailando `extract_kinetic_features` (y up), acceleration precedence fixed."""
    t, j, _ = pos.shape
    dt = 1.0 / fps
    out = []
    for joint in range(j):
        eh = ev = ex = 0.0
        for i in range(1, t):
            v, nv, a, na = np.zeros(3), 0, np.zeros(3), 0
            for k in range(i - window, i + window + 1):
                if k - 1 >= 0 and k < t:
                    v += pos[k, joint] - pos[k - 1, joint]
                    nv += 1
                if k - 1 >= 0 and k + 1 < t:
                    a += ((pos[k + 1, joint] - pos[k, joint]) / dt - (pos[k, joint] - pos[k - 1, joint]) / dt) / dt
                    na += 1
            v /= nv * dt
            eh += v[0] ** 2 + v[2] ** 2
            ev += v[1] ** 2
            ex += np.linalg.norm(a / na)
        out += [eh / (t - 1), ev / (t - 1), ex / (t - 1)]
    return np.array(out)


def test_kinetic_features_of_constant_speed_and_constant_acceleration():
    fps, t = 30.0, 40
    time = np.arange(t) / fps
    pos = np.zeros((t, 3, 3))
    pos[:, 0] = np.stack([0.6 * time, np.zeros(t), 0.8 * time], -1)  # 1.0 unit/s horizontally
    pos[:, 1, 1] = 2.0 * time  # 2 unit/s straight up
    pos[:, 2, 0] = 0.5 * 3.0 * time ** 2  # 3 unit/s^2 along x
    f = kinetic_features(pos, fps).reshape(3, 3)
    np.testing.assert_allclose(f[0], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(f[1], [0.0, 4.0, 0.0], atol=1e-9)
    assert f[2, 1] == pytest.approx(0.0, abs=1e-12) and f[2, 2] == pytest.approx(3.0)
    # Velocities are per second: the same positions read at 60 FPS move twice as fast.
    np.testing.assert_allclose(kinetic_features(pos, 60.0).reshape(3, 3)[:2, :2], 4 * f[:2, :2], rtol=1e-9)


def test_kinetic_features_match_bailando_loops_and_ignore_translation():
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(size=(17, 4, 3)), axis=0)
    f = kinetic_features(pos, 24.0)
    assert f.shape == (12,)
    np.testing.assert_allclose(f, _bailando_reference(pos, 24.0), rtol=1e-10)
    np.testing.assert_allclose(kinetic_features(pos + [5.0, -2.0, 7.0], 24.0), f, rtol=1e-10)
    with pytest.raises(KineticError):
        kinetic_features(pos[:2], 30.0)
    with pytest.raises(KineticError):
        kinetic_features(pos, 0.0)


# ------------------------------------------------------------------------------ Fréchet distance
def _exact_samples(rng, mean, cov, n):
    """n samples whose sample mean and unbiased covariance are exactly `mean` and `cov`."""
    z = rng.normal(size=(n, len(mean)))
    z -= z.mean(0)
    z = z @ np.linalg.inv(np.linalg.cholesky(np.cov(z, rowvar=False))).T  # whitened: cov = I
    return z @ np.linalg.cholesky(cov).T + mean


def test_frechet_distance_of_identical_sets_is_zero():
    feats = np.random.default_rng(1).normal(size=(12, 30))  # fewer samples than dimensions
    assert frechet_distance(feats, feats) == pytest.approx(0.0, abs=1e-8)
    assert fid(feats, feats) == pytest.approx(0.0, abs=1e-8)


def test_frechet_distance_of_two_gaussians_is_the_closed_form():
    rng = np.random.default_rng(2)
    mu_a, mu_b = np.array([0.0, 1.0, 2.0]), np.array([1.0, -1.0, 2.0])
    s_a = np.diag([1.0, 4.0, 9.0])
    s_b = np.diag([4.0, 1.0, 1.0])
    # Commuting (diagonal) covariances: |mu_a - mu_b|^2 + sum (sqrt(s_a) - sqrt(s_b))^2.
    expected = 5.0 + (1 - 2) ** 2 + (2 - 1) ** 2 + (3 - 1) ** 2
    assert frechet_distance_from_stats(mu_a, s_a, mu_b, s_b) == pytest.approx(expected)
    a, b = _exact_samples(rng, mu_a, s_a, 50), _exact_samples(rng, mu_b, s_b, 80)
    assert frechet_distance(a, b) == pytest.approx(expected, rel=1e-9)
    # A general pair: tr(S_a + S_b - 2 (S_a^1/2 S_b S_a^1/2)^1/2) from eigen-decompositions.
    m = rng.normal(size=(3, 3))
    s_c = m @ m.T + 0.1 * np.eye(3)
    w, v = np.linalg.eigh(s_a)
    root = v @ np.diag(np.sqrt(w)) @ v.T
    inner = np.linalg.eigvalsh(root @ s_c @ root)
    general = 5.0 + np.trace(s_a) + np.trace(s_c) - 2 * np.sqrt(inner).sum()
    c = _exact_samples(rng, mu_b, s_c, 40)
    assert frechet_distance(a, c) == pytest.approx(general, rel=1e-9)


def test_normalized_fid_is_per_dimension_scale_free_and_aggregates_per_skeleton():
    rng = np.random.default_rng(3)
    gen_a, ref_a = rng.normal(size=(10, 6)), rng.normal(0.5, 1.0, size=(8, 6))
    scale = np.array([0.3, 1.0, 1e3, 1.0, 10.0, 0.5])  # dims far above the std floor
    assert fid(gen_a * scale, ref_a * scale) == pytest.approx(fid(gen_a, ref_a), rel=1e-9)
    assert fid(gen_a * 1e-6, ref_a * 1e-6) == pytest.approx(fid(gen_a, ref_a), rel=1e-9)
    assert frechet_distance(gen_a * scale, ref_a * scale) != pytest.approx(frechet_distance(gen_a, ref_a))
    gen_b, ref_b = rng.normal(size=(7, 9)), rng.normal(size=(6, 9))  # another joint count
    report = per_skeleton_fid({"raptor": gen_a, "crab": gen_b}, {"raptor": ref_a, "crab": ref_b})
    assert report.per_skeleton["raptor"] == pytest.approx(fid(gen_a, ref_a))
    assert report.mean == pytest.approx((fid(gen_a, ref_a) + fid(gen_b, ref_b)) / 2)
    with pytest.raises(FidError):
        per_skeleton_fid({"raptor": gen_a}, {"crab": ref_b})
    with pytest.raises(FidError):
        frechet_distance(gen_a, gen_b)  # different skeletons cannot be compared directly
    with pytest.raises(FidError):
        frechet_distance(gen_a[:1], ref_a)


def test_normalized_fid_floors_a_near_constant_reference_dimension():
    # A joint that barely moves in every reference (std of rounding size) while the generated
    # clips move it: its std is raised to STD_FLOOR x the median std, so it weighs like a
    # dimension of that std instead of deciding the score alone (1e18 unfloored).
    from unimate_jax.metrics.fid import STD_FLOOR

    rng = np.random.default_rng(6)
    gen, ref = rng.normal(size=(6, 5)), rng.normal(size=(8, 5))
    gen[:, 4] = 1.0 + 0.01 * rng.normal(size=6)  # moved by 1 where the reference is still
    ref[:, 4] = 1e-9 * rng.normal(size=8)
    d = fid(gen, ref)
    ref_tighter = ref.copy()
    ref_tighter[:, 4] *= 1e-3
    assert fid(gen, ref_tighter) == pytest.approx(d, rel=1e-9)  # capped: below the floor, std does not matter
    floor = STD_FLOOR * np.median(ref.std(0))
    mean, std = ref.mean(0), np.maximum(ref.std(0), floor)
    assert d == pytest.approx(frechet_distance((gen - mean) / std, (ref - mean) / std), rel=1e-9)
    assert (1.0 / floor) ** 2 < d < 2 * (1.0 / floor) ** 2 + 100  # the mean shift of 1 / floor sigmas
    still = np.zeros((4, 3))
    assert fid(still, still) == 0.0  # a reference still in every dimension stays unscaled


def test_frechet_distance_survives_singular_covariances():
    # Rank-1 sets in 20 dimensions: sqrtm of a singular product, the classic FID failure case.
    rng = np.random.default_rng(4)
    direction = rng.normal(size=20)
    a = rng.normal(size=(5, 1)) * direction
    b = rng.normal(size=(5, 1)) * direction + 0.1
    d = frechet_distance(a, b)
    assert np.isfinite(d) and d >= 0.0
    assert frechet_distance(a, a + 1.0) == pytest.approx(20.0, rel=1e-6)  # only the means differ


# ------------------------------------------------------------------------------ diversity
def test_diversity_of_identical_and_of_known_samples():
    base = np.random.default_rng(5).normal(size=(8, 4, 3))
    assert diversity(np.stack([base] * 5)) == 0.0
    # Two samples 5 apart at every joint and frame (a 3-4-5 offset).
    assert diversity(np.stack([base, base + [3.0, 4.0, 0.0]])) == pytest.approx(5.0)
    # Three samples shifted by 0, 1 and 3 along x: pair distances 1, 3 and 2.
    assert diversity(np.stack([base, base + [1.0, 0, 0], base + [3.0, 0, 0]])) == pytest.approx(2.0)
    # Per-joint distances are averaged, not summed: one joint 6 apart, three joints 0 apart.
    other = base.copy()
    other[:, 0, 2] += 6.0
    assert diversity(np.stack([base, other])) == pytest.approx(1.5)
    with pytest.raises(DiversityError):
        diversity(base[None])
    with pytest.raises(DiversityError):
        diversity(np.stack([base, np.full_like(base, np.nan)]))


# ------------------------------------------------------------------------------ control figures
def test_body_height_is_the_vertical_extent_floored_for_flat_rigs():
    from unimate_jax.animation import Animation
    from unimate_jax.metrics.control import BODY_HEIGHT_FLOOR, body_height, control_figures
    from unimate_jax.skeleton import Skeleton

    standing, _ = Skeleton.from_parents([-1, 0, 1], [[0, 0, 0], [0, 2.0, 0], [1.0, 0, 0]], ["Hips", "Spine", "Arm"])
    assert body_height(standing) == pytest.approx(2.0)  # taller than the floor: the vertical extent
    flat, _ = Skeleton.from_parents([-1, 0, 1, 2], [[0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]],
                                    ["Head", "Spine", "Spine1", "Tail"])
    assert body_height(flat) == pytest.approx(BODY_HEIGHT_FLOOR * 3.0)  # lying flat: 0.1 of its length
    t = 5
    rot = np.zeros((t, 4, 4))
    rot[..., 0] = 1.0
    root = np.zeros((t, 3))
    root[:, 0] = np.linspace(0.0, 0.6, t)  # crawls 0.6 = two body heights of 0.3
    fig = control_figures(Animation(flat, rot, root, 30.0))
    assert fig.travel == pytest.approx(2.0) and fig.lift == 0.0
    assert fig.jitter == pytest.approx(0.0, abs=1e-9)  # constant velocity: no second difference
    shaken = root.copy()
    shaken[:, 2] = 0.003 * (-1.0) ** np.arange(t)  # +-0.01 body heights sideways every frame
    fig = control_figures(Animation(flat, rot, shaken, 30.0))
    assert fig.jitter == pytest.approx(100 * 4 * 0.003 / 0.3)  # |second difference| = 4 x 0.003
