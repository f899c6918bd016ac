"""Draw a seeded random sample of mutant names for ``make mutation``'s ``SAMPLE``:
``python -m proofs.mutation.sample SEED N [FILE ...] > proofs/mutation/sample-DATE.txt``.

The names are mutmut 3's own (its generator, run on each file without running any test), so
they match the names ``mutmut run`` gives at the same source; FILE defaults to the trusted base
of ``proofs/mutation/run.sh``. Needs the ``mutmut`` package (``pip install mutmut==3.8.1``)."""

from __future__ import annotations

import io
import random
import sys
from pathlib import Path

TRUSTED = (  # MUTATE's default in run.sh (sample-2026-12-21/22.txt were drawn before types.py joined)
    "shield/types.py",
    "shield/kinematics.py",
    "shield/dynamics.py",
    "shield/verifier.py",
    "shield/tracker.py",
    "shield/batch/types.py",
    "shield/batch/dynamics.py",
    "shield/batch/kinematics.py",
    "shield/batch/verifier.py",
)


def mutant_names(path: Path) -> list[str]:
    """Every mutant name mutmut generates for ``path`` (relative to the repository root)."""
    from mutmut.__main__ import write_all_mutants_to_file
    from mutmut.utils.format_utils import get_mutant_name

    mutated = write_all_mutants_to_file(out=io.StringIO(), source=path.read_text(), filename=path)
    return [get_mutant_name(path, name) for name in mutated.mutant_names]


def _mutmut_config_dir() -> None:
    """mutmut reads its ``[mutmut]`` configuration from the working directory when imported;
    the repo has none (``run.sh`` writes it into its scratch copy), so work from a temporary
    directory that has one and links ``shield`` (the names are relative to it)."""
    import atexit
    import os
    import shutil
    import tempfile

    root = Path(__file__).resolve().parents[2]
    work = Path(tempfile.mkdtemp(prefix="shield-sample."))
    (work / "setup.cfg").write_text("[mutmut]\nsource_paths = shield\n")
    (work / "shield").symlink_to(root / "shield")
    os.chdir(work)
    atexit.register(shutil.rmtree, work, True)


def main(argv: list[str]) -> int:
    seed, n = int(argv[0]), int(argv[1])
    _mutmut_config_dir()
    names = [m for f in (argv[2:] or TRUSTED) for m in mutant_names(Path(f))]
    print(f"{len(names)} mutants", file=sys.stderr)
    print("\n".join(random.Random(seed).sample(names, n)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
