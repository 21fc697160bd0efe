"""Config files by path[:variant] and key=value overrides."""
import textwrap
from pathlib import Path

import pytest

from unimate_jax.config_loading import ConfigError, apply_overrides, load_config


@pytest.fixture()
def config_file(tmp_path):
    path = tmp_path / "cfg.py"
    path.write_text(textwrap.dedent("""
        import ml_collections
        def get_config(arg=""):
            c = ml_collections.ConfigDict()
            c.model = ml_collections.ConfigDict({"width": 8, "dropout": 0.5, "buckets": (16, 32)})
            c.variant = arg
            return c
    """))
    return path


def test_variant_is_passed_and_overrides_apply(config_file):
    config = load_config(f"{config_file}:small,fused")
    assert config.variant == "small,fused"
    apply_overrides(config, ["model.width=32", "model.dropout=1", "model.buckets=[8, 16]"])
    assert config.model.width == 32
    assert config.model.dropout == 1.0 and isinstance(config.model.dropout, float)
    assert config.model.buckets == (8, 16)


@pytest.mark.parametrize("override, message", [
    ("model.depth=3", "unknown config key 'model.depth'"),
    ("optim.lr=1", "unknown config key 'optim'"),
    ("model.width", "key=value"),
    ("model.width='wide'", "bad value"),
])
def test_bad_overrides(config_file, override, message):
    with pytest.raises(ConfigError, match=message):
        apply_overrides(load_config(str(config_file)), [override])


def test_missing_or_broken_config(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(str(tmp_path / "nope.py"))
    broken = tmp_path / "broken.py"
    broken.write_text("def get_config(arg):\n    return 1 / 0\nraise RuntimeError('boom')\n")
    with pytest.raises(ConfigError, match="RuntimeError: boom"):
        load_config(str(broken))
    empty = tmp_path / "empty.py"
    empty.write_text("x = 1\n")
    with pytest.raises(ConfigError, match="no get_config"):
        load_config(str(empty))


def test_error_inside_get_config_is_a_config_error(tmp_path):
    """A config's own complaint (any exception from get_config) is a ConfigError naming the spec,
    which the CLI prints as one line."""
    cfg = tmp_path / "variants.py"
    cfg.write_text("def get_config(arg=''):\n    raise ValueError(f'unknown variant {arg!r}')\n")
    with pytest.raises(ConfigError, match=r"variants\.py:nope: ValueError: unknown variant 'nope'"):
        load_config(f"{cfg}:nope")


def test_one_config_error_class():
    from unimate_jax import errors
    from unimate_jax.model import config as model_config
    from unimate_jax.train import config as train_config

    assert ConfigError is errors.ConfigError is model_config.ConfigError is train_config.ConfigError
    assert issubclass(ConfigError, errors.UnimateError) and issubclass(ConfigError, ValueError)
    # one integer-token parser for the model and the train variants
    config = train_config.add_sections(model_config.base_config())
    for variant, message in (("frames=x", "frames=N needs an integer, got 'x'"),
                             ("batch=x", "batch=N needs an integer, got 'x'")):
        with pytest.raises(ConfigError, match=message):
            model_config.apply_variants(config, variant, train_config.TRAIN_VARIANTS)
    model_config.apply_variants(config, "batch=16,blocks=3", train_config.TRAIN_VARIANTS)
    assert (config.train.batch_size, config.model.num_blocks) == (16, 3)


def test_one_variant_parser_for_every_config():
    """Model/train, curation and split configs read their tokens with config_loading.apply_variants:
    an unknown token is one ConfigError listing the valid ones, raised before any token is applied."""
    from unimate_jax.config_loading import apply_variants, parse_variants, set_int, set_value

    assert parse_variants(" a, b=1 ,,c=") == [("a", None), ("b", "1"), ("c", "")]
    config = {"x": {"n": 0, "flag": False}}
    handlers = {"n": set_int("x.n"), "on": set_value("x.flag", True)}
    with pytest.raises(ConfigError, match=r"unknown thing variant 'bogus'; valid: n, on"):
        apply_variants(config, "on,bogus", handlers, what="thing")
    assert config == {"x": {"n": 0, "flag": False}}  # nothing applied
    assert apply_variants(config, "on, n=3", handlers) == {"x": {"n": 3, "flag": True}}
    with pytest.raises(ConfigError, match="n=N needs an integer, got 'x'"):
        apply_variants(config, "n=x", handlers)
    root = Path(__file__).resolve().parents[1]
    for spec, word in ((f"{root}/configs/curation.py:strict,bogus", "curation"),
                       (f"{root}/configs/eval/zoo_heldout.py:tiny,bogus", "zoo_heldout"),
                       (f"{root}/configs/eval/truebones.py:bogus", "truebones"),
                       (f"{root}/configs/tiny.py:bogus", "config")):
        with pytest.raises(ConfigError, match=f"unknown {word} variant 'bogus'; valid: "):
            load_config(spec)
    with pytest.raises(ConfigError, match="rigs=N needs an integer"):
        load_config(f"{root}/configs/eval/zoo_heldout.py:rigs=many")


def test_tiny_config_sets_its_text_widths_once():
    root = Path(__file__).resolve().parents[1]
    config = load_config(f"{root}/configs/tiny.py")
    assert config.data.text_encoder == "minilm" and (config.model.text_dim, config.model.name_dim) == (384, 384)
    assert "MODEL_VARIANTS" not in (root / "configs/tiny.py").read_text()


def test_loader_keys_have_one_owner():
    """config.data holds the loader's own settings; the batch size, joint buckets and descriptor
    sizes come from train/model (train.task.loader_config), never from config.data."""
    from unimate_jax.data import loader
    from unimate_jax.train import task

    config = load_config(str(Path(__file__).resolve().parents[1] / "configs/tiny.py"))
    own = set(loader.settings_config().keys())
    assert own <= set(config.data.keys())
    assert not {"global_batch_size", "joint_buckets", "m", "max_hops", "max_depth"} & set(config.data.keys())
    lc = task.loader_config(config)
    assert set(lc.keys()) == set(loader.default_config().keys())
    assert (lc.global_batch_size, tuple(lc.joint_buckets), lc.m, lc.max_hops, lc.max_depth) == (
        8, (8, 16, 32, 64, 128), 8, 8, 8)
    assert lc.num_frames == config.data.num_frames == 8 and lc.augment == config.data.augment
