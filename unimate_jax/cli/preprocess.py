"""`unimate preprocess`: curate BVH/glTF sources into training shards (`data.curation`, Alg. 1)."""
from __future__ import annotations

import argparse
from pathlib import Path

from unimate_jax import config_loading
from unimate_jax.data import curation


def main(argv: list[str] | None = None) -> int:
    """`unimate preprocess SRC... --out DIR [--captions FILE] [--config FILE[:variant]] [--set k=v]`."""
    parser = argparse.ArgumentParser(prog="unimate preprocess",
                                     description="curate BVH/glTF sources into training shards (paper Alg. 1)")
    parser.add_argument("sources", nargs="+", help="source folders (walked recursively) or files")
    parser.add_argument("--out", required=True, help="output dataset folder")
    parser.add_argument("--captions", action="append", default=[],
                        help="caption file (.json or .csv); may be repeated")
    parser.add_argument("--config", default=None, help="curation config, path.py[:variant] (default: built-in)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set static_threshold=0.02")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    args = parser.parse_args(argv)
    cfg = config_loading.load_config(args.config) if args.config else curation.default_config()
    config_loading.apply_overrides(cfg, args.set)
    report = curation.preprocess(args.sources, args.out, cfg, caption_files=args.captions, progress=not args.quiet)
    if not args.quiet:
        print(report.table())
    print(f"wrote {report.summary['clips_out']} clips to {args.out} (report: {Path(args.out) / curation.REPORT})")
    return 0
