"""``jaxuw check``: verify a run directory without running anything (:mod:`jaxuw.run.manifest`);
``jaxuw cache info | clear``: the compile cache (:mod:`jaxuw.run.compile_cache`)."""

from __future__ import annotations

import os

from jaxuw.config import ConfigError
from jaxuw.opt.seeds import SEEDS_FILE
from jaxuw.run import compile_cache
from jaxuw.run.manifest import DERIVED, PREVIOUS, describe
from jaxuw.run.rundir import CHECKPOINT, check_resumable, is_run_dir, run_budget


def cmd_check(args) -> int:
    out = args.run_dir
    if not os.path.isdir(out):
        raise ConfigError(f"check: no run directory {out!r}")
    dirs = [out]
    if os.path.exists(os.path.join(out, SEEDS_FILE)):  # a multi-seed run: every seed's directory
        dirs = sorted(os.path.join(out, d) for d in os.listdir(out) if d.startswith("seed-"))
    for d in dirs:  # `jaxuw tune --resume` refuses a folder that is not a run in one line: so does check
        if not is_run_dir(d):
            raise ConfigError(f"check: {d!r} holds no jaxuw run (no config.toml or {CHECKPOINT})")
    sound = True
    for d in dirs:
        if len(dirs) > 1:
            print(f"{d}:")
        lines = describe(d, run_budget(d))
        try:
            verdict = check_resumable(d, "check")
            # a run stopped between renaming its checkpoint and writing the next one continues from the
            # previous checkpoint, which the manifest vouches for (no warning): sound
            between = verdict.checkpoint == PREVIOUS and not verdict.warning
            # a run stopped after its newest checkpoint but before the manifest: the derived files may
            # be newer than the manifest too, and a resume rewrites them from the checkpoint: sound
            newer = any(f.name == CHECKPOINT and f.status == "newer" for f in verdict.findings)
            sound &= not verdict.warning and all(
                f.status not in ("damaged", "missing")
                or (between and f.name == CHECKPOINT)
                or (newer and f.name in DERIVED)
                for f in verdict.findings
            )
        except ConfigError as exc:
            sound = False
            if not any(line.startswith("not resumable") for line in lines):
                lines.append(f"not resumable: {exc}")
        for line in lines:
            print(("  " if len(dirs) > 1 else "") + line)
    return 0 if sound else 2


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def cmd_cache(args) -> int:
    root = compile_cache.cache_dir()
    if args.action == "clear":
        gone = compile_cache.clear(root)
        print(f"cleared {root}: {gone['files']} file(s), {_mb(gone['bytes'])}")
        return 0
    i = compile_cache.info(root)
    print(f"location     {i['location']}{'' if i['on'] else ' (off: JAXUW_COMPILE_CACHE=0)'}")
    print(f"programs     {i['programs']} ({_mb(i['programs_bytes'])}): jaxuw's compiled evaluators")
    print(f"jax entries  {i['jax_entries']} ({_mb(i['jax_bytes'])}): JAX's persistent compilation cache")
    print(
        f"size         {_mb(i['bytes'])} of {_mb(i['limit_bytes'])} (least recently used evicted first; "
        f"{compile_cache.MAX_MB_ENV} or [evaluator] cache_max_mb)"
    )
    return 0
