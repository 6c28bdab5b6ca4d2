"""Mutation testing of nhh_pin with mutmut 3: runs it on a subset of the modules and prints the score.

The configuration is ``[tool.mutmut]`` in ``pyproject.toml`` (the package copied whole, the core
modules mutated, the in-process tests only). This script runs mutmut in a scratch copy of the project
(``--workdir``, default ``out/mutation``: the checkout is never touched), optionally narrowing the mutated
files with ``--paths``, then prints killed / survived / untested mutants, the score and the survivors.

  scripts/mutation_test.py --paths nhh_pin/transmission.py nhh_pin/reduced_fk.py --max-children 2
  scripts/mutation_test.py --count-only          # mutants per file of the configured modules, no tests run
  scripts/mutation_test.py --sample 1200 --seed 1 # a uniform random sample of the mutants, with a 95 % interval

Score = detected (killed, timeout, caught by the type check) / mutants that tests reach; mutants
no test reaches are listed separately (mutmut's own badge counts them as survivors). Exit status 1
if ``--fail-under`` is not met.

``--sample N``: mutants that survive in functions every test reaches (the device's construction)
each cost the whole selection (~3 min here), so the full core set takes hours on 2 cores. A uniform
random sample of N mutants (``--seed``) estimates the score of the whole set; the script prints the
Wilson 95 % interval. Results already in the workdir (``--keep``) are reused, not re-run.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import random
import shutil
import subprocess
import sys
import time
import tomllib
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: detected mutants (mutmut's statuses); "suspicious" ones count as not detected
STATUS_KILLED = ("killed", "timeout", "caught by type check", "segfault")
#: mutants outside the score: no test reaches them, or they were not run
STATUS_UNTESTED = ("no tests", "skipped", "not checked", "check was interrupted by user")


def mutmut_config(root: Path) -> dict:
    return tomllib.loads((root / "pyproject.toml").read_text()).get("tool", {}).get("mutmut", {})


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def pyproject_with(root: Path, overrides: dict) -> str:
    """The project's pyproject.toml with its [tool.mutmut] table replaced by the merged configuration."""
    lines, out, skip = (root / "pyproject.toml").read_text().splitlines(), [], False
    for line in lines:
        if line.strip().startswith("["):
            skip = line.strip() == "[tool.mutmut]"
        if not skip:
            out.append(line)
    cfg = {**mutmut_config(root), **overrides}
    out += ["", "[tool.mutmut]"] + [f"{k} = {_toml_value(v)}" for k, v in cfg.items()]
    return "\n".join(out) + "\n"


def prepare_workdir(root: Path, workdir: Path, overrides: dict, keep: bool) -> None:
    """A copy of the sources, tests and extra files mutmut needs, with the merged configuration."""
    if workdir.exists() and not keep:
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    cfg = {**mutmut_config(root), **overrides}
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for rel in [*cfg.get("source_paths", ["nhh_pin"]), "tests", *cfg.get("also_copy", [])]:
        src, dst = root / rel, workdir / rel
        if src.is_dir():
            shutil.copytree(src, dst, ignore=ignore, dirs_exist_ok=True)
        elif src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    (workdir / "pyproject.toml").write_text(pyproject_with(root, overrides))


def mutated_files(workdir: Path, cfg: dict) -> list[Path]:
    files = []
    for sp in cfg.get("source_paths", ["nhh_pin"]):
        for p in sorted((workdir / sp).rglob("*.py")):
            rel = str(p.relative_to(workdir))
            if any(fnmatch.fnmatch(rel, pat) for pat in cfg.get("only_mutate", ["*"])) and not any(
                    fnmatch.fnmatch(rel, pat) for pat in cfg.get("do_not_mutate", [])):
                files.append(Path(rel))
    return files


def count_mutants(workdir: Path, files: list[Path]) -> dict[str, int]:
    """Mutants per file (mutmut's own generator; an internal API, so run in a child in the workdir)."""
    code = ("import json, sys, pathlib\n"
            "from mutmut.mutation.file_mutation import create_mutations\n"
            "print(json.dumps({f: len(create_mutations(f, pathlib.Path(f).read_text())[1]) for f in sys.argv[1:]}))\n")
    r = subprocess.run([sys.executable, "-c", code, *map(str, files)], cwd=workdir, capture_output=True, text=True,
                       check=True)
    return json.loads(r.stdout)


def mutmut(workdir: Path, *args: str, log: Path | None = None) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("mutmut")
    cmd = [str(exe) if exe.exists() else "mutmut", *args]
    # mutmut forks a worker per mutant from a process that has run the tests: a thread pool left in it
    # (OpenBLAS, OpenMP, numba's) deadlocks the forked children on a lock its threads held (measured: workers
    # asleep on a futex until mutmut's timeout). One thread each, and no pool is ever started.
    threads = {k: "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
    # the compiled laws run as Python (numba.njit returns each function as it is), where mutmut's
    # trampolines can run: the laws are mutated like any other code
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_DISABLE_JIT": "1", **threads}
    if log is None:
        return subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, env=env)
    with open(log, "w") as f:
        return subprocess.run(cmd, cwd=workdir, stdout=f, stderr=subprocess.STDOUT, text=True, env=env)


def results(workdir: Path) -> dict[str, str]:
    """Status of every mutant (``mutmut results --all true``)."""
    r = mutmut(workdir, "results", "--all", "true")
    out = {}
    for line in r.stdout.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep:
            out[name] = status
    return out


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval [%] of a proportion ``k / n`` (95 % for ``z = 1.96``)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return 100.0 * (centre - half), 100.0 * (centre + half)


def module_of(mutant: str) -> str:
    return mutant.split(".x\u01c1")[0].split(".x_")[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--paths", nargs="+", metavar="FILE_OR_GLOB",
                    help="files to mutate, e.g. nhh_pin/transmission.py (default: only_mutate of pyproject.toml)")
    ap.add_argument("--tests", nargs="+", metavar="PATH",
                    help="test files or directories to run (default: pytest_add_cli_args_test_selection of pyproject.toml)")
    ap.add_argument("--max-children", type=int, default=2, help="parallel test workers (default 2, the CI machine)")
    ap.add_argument("--workdir", type=Path, default=ROOT / "out" / "mutation",
                    help="scratch copy of the project where mutmut runs (default out/mutation)")
    ap.add_argument("--keep", action="store_true",
                    help="reuse the workdir's results (only re-test new mutants) instead of starting afresh")
    ap.add_argument("--count-only", action="store_true", help="count the mutants per file and stop")
    only = ap.add_mutually_exclusive_group()
    only.add_argument("--sample", type=int, default=None, metavar="N",
                      help="run a uniform random sample of N mutants only (the score with its 95 %% interval)")
    only.add_argument("--names", type=Path, default=None, metavar="FILE",
                      help="run only the mutants named in FILE (one per line; e.g. the survivors of a sample, again)")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    ap.add_argument("--fail-under", type=float, default=None, metavar="PERCENT",
                    help="exit with status 1 if the score is below PERCENT")
    args = ap.parse_args(argv)

    overrides = {"only_mutate": args.paths} if args.paths else {}
    if args.tests:
        overrides["pytest_add_cli_args_test_selection"] = args.tests
    workdir = args.workdir.resolve()
    if workdir == ROOT or ROOT.is_relative_to(workdir):
        ap.error("--workdir must not contain the checkout")
    prepare_workdir(ROOT, workdir, overrides, args.keep)
    cfg = mutmut_config(workdir)
    files = mutated_files(workdir, cfg)
    if not files:
        ap.error(f"no file matches {cfg.get('only_mutate')}")
    counts = count_mutants(workdir, files)
    print(f"{'file':40s} mutants")
    for f, n in counts.items():
        print(f"{f:40s} {n:7d}")
    print(f"{'total':40s} {sum(counts.values()):7d}")
    if args.count_only:
        return 0

    print(f"\nmutmut run --max-children {args.max_children} in {workdir} (log: mutmut.log) ...", flush=True)
    t0 = time.perf_counter()
    run = ["run", "--max-children", str(args.max_children)]
    sample: list[str] | None = None
    if args.sample is not None:
        # generate the mutants and the test statistics, run none, then draw the sample from every name
        r = mutmut(workdir, *run, "no_such_mutant_name", log=workdir / "mutmut-generate.log")
        names = sorted(results(workdir))
        if not names:
            print((workdir / "mutmut-generate.log").read_text()[-3000:])
            print("mutmut generated no mutants")
            return 2
        order = list(names)
        random.Random(args.seed).shuffle(order)  # a prefix of a random order: a larger N extends a smaller one
        sample = order[:min(args.sample, len(names))]
        print(f"sample: {len(sample)} of {len(names)} mutants (seed {args.seed})", flush=True)
        run += sample
    elif args.names is not None:
        sample = [n.strip() for n in args.names.read_text().splitlines() if n.strip()]
        print(f"named: {len(sample)} mutants from {args.names}", flush=True)
        run += sample
    r = mutmut(workdir, *run, log=workdir / "mutmut.log")
    elapsed = time.perf_counter() - t0
    if r.returncode != 0:
        print((workdir / "mutmut.log").read_text()[-3000:])
        print(f"mutmut run failed (exit {r.returncode})")
        return 2
    status = results(workdir)
    if sample is not None:
        status = {n: status.get(n, "not checked") for n in sample}
    per_module: dict[str, Counter] = {}
    for name, st in status.items():
        per_module.setdefault(module_of(name), Counter())[st] += 1
    total = Counter(status.values())
    tested = sum(n for s, n in total.items() if s not in STATUS_UNTESTED)
    killed = sum(total[s] for s in STATUS_KILLED)
    score = 100.0 * killed / tested if tested else 0.0
    print(f"\n{'module':32s} {'killed':>7s} {'survived':>9s} {'no tests':>9s} {'other':>6s} {'score':>7s}")
    for mod, c in sorted(per_module.items()):
        t = sum(n for s, n in c.items() if s not in STATUS_UNTESTED)
        k = sum(c[s] for s in STATUS_KILLED)
        other = sum(n for s, n in c.items() if s not in ("killed", "survived", "no tests"))
        print(f"{mod:32s} {k:7d} {c['survived']:9d} {c['no tests']:9d} {other:6d} "
              f"{(100.0 * k / t if t else 0.0):6.1f}%")
    survivors = sorted(n for n, s in status.items() if s == "survived")
    print(f"\nscore {score:.1f}% ({killed} killed of {tested} mutants with tests; {total['no tests']} without tests; "
          f"{len(status)} in all) in {elapsed:.0f} s with {args.max_children} workers")
    if survivors:
        print(f"survivors ({len(survivors)}; show one with: cd {workdir} && mutmut show NAME):")
        for n in survivors:
            print("  ", n)
    if sample is not None and tested:
        lo, hi = wilson_interval(killed, tested)
        print(f"sample estimate of the score of all mutants with tests: {score:.1f}% (95 % interval {lo:.1f}-{hi:.1f}%)")
    if args.fail_under is not None and score < args.fail_under:
        print(f"score {score:.1f}% < --fail-under {args.fail_under}%")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
