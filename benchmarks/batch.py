"""Batched evaluation over speeds vs the speeds one by one, and the cost and memory of one
gradient. Not a test: prints JSON rows and writes benchmarks/results/batch.json.

Parts:

* throughput: one design at ``--rpms`` × ``--seeds`` (sine shaker, small hole): the loop over
  speeds (``jitted_ensemble``, one compilation shared by all speeds, each speed's seeds vmapped —
  the most favourable loop), the batch with ``chunk="auto"`` (seeds per vmap, a compiled scan over
  the speeds), the batch as one vmap over all members, and the batch sharded over 2 CPU devices
  (a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``). Run times are the best
  of 3 compiled calls; compile times are the first call minus that.
* gradient cost and memory, one member (one speed, one packing): the forward run, the forward-mode
  derivative (one ``jvp``; with the reference tangent and with ``Model.tangent="native"``, the
  C++ dual-number block), the whole design gradient d/d(diameter, fill, restitution) with native
  tangents — by ``jacfwd`` and, as the ``forward`` estimator runs it, the value and the three
  derivatives from one pass (``vmap`` of ``jvp`` with the value unbatched) — and reverse mode with
  and without block checkpointing (``--skip reverse`` leaves those out: their compilation takes
  minutes); run time (best of ``--grad-repeats`` calls) relative to the forward run, and XLA's
  compiled memory analysis (temporaries + arguments + outputs, bytes) of each program.

    python benchmarks/batch.py                 # ≈ 3–6 min on the shared 2-core machine
    python benchmarks/batch.py --rpms 200:1200:200 --seeds 4 --duration 2e-3
    python benchmarks/batch.py --skip vmap,sharded,reverse --grad-repeats 15   # gradient costs only
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import gearpd_jax.design.batch as B
from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.cli.options import parse_range
from gearpd_jax.design import objective as D
from gearpd_jax.rollout import resolve_backend

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def _spec(a):
    return D.DesignSpec(rpm=600.0, excitation="sine", seeds=tuple(range(a.seeds)), settle=a.settle,
                        duration=a.duration, config={"hole_depth_mm": a.hole_depth_mm})


REPEATS = 3  # run times: the best of this many compiled calls (the machine is shared)


def _twice(fn, repeats=None):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats or REPEATS):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        runs.append(time.perf_counter() - t0)
    run = min(runs)
    return out, run, max(0.0, first - run)


def _sharded(a):
    """The batch over 2 host devices, in a subprocess (the device count is fixed at start-up)."""
    code = (
        "import json, sys, time\n"
        "sys.argv = sys.argv[:1] + " + repr(_argv(a)) + "\n"
        "sys.path.insert(0, " + repr(os.path.dirname(os.path.abspath(__file__))) + ")\n"
        "import batch as bb\n"
        "print(json.dumps(bb._sharded_child(bb._args())))\n"
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu",
               PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                           os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        return {"error": r.stderr[-2000:]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _sharded_child(a):
    spec = _spec(a)
    rpms = parse_range(a.rpms, "--rpms")
    x = (a.diameter_mm, a.fill, a.restitution)
    sb = B.prepare_speeds(spec, rpms, [x])
    ev, run, comp = _twice(lambda: B.evaluate_speeds(spec, rpms, *x, batch=sb, devices=2))
    return {"devices": ev.devices, "chunk": ev.chunk, "run_s": run, "compile_s": comp,
            "per_seed_J": ev.per_seed_J.tolist()}


def _argv(a):
    return [f"--{k.replace('_', '-')}={v}" for k, v in vars(a).items() if k not in ("out", "skip")]


def _args(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--rpms", default="200:1200:200")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--diameter-mm", type=float, default=4.0)
    p.add_argument("--fill", type=float, default=0.6)
    p.add_argument("--restitution", type=float, default=0.7)
    p.add_argument("--hole-depth-mm", type=float, default=15.0)
    p.add_argument("--settle", type=float, default=5e-4)
    p.add_argument("--duration", type=float, default=1e-3)
    p.add_argument("--skip", default="", help="comma list of parts to skip: vmap,sharded,memory,reverse")
    p.add_argument("--grad-repeats", type=int, default=2, help="timed calls per gradient program (best)")
    p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "batch.json"))
    return p.parse_args(argv)


def _memory(compiled):
    m = compiled.memory_analysis()
    if m is None:
        return None
    return {"temp_bytes": int(m.temp_size_in_bytes), "argument_bytes": int(m.argument_size_in_bytes),
            "output_bytes": int(m.output_size_in_bytes),
            "total_bytes": int(m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes)}


def main(argv=None):
    a = _args(argv)
    skip = set(filter(None, a.skip.split(",")))
    spec = _spec(a)
    rpms = parse_range(a.rpms, "--rpms")
    x = (a.diameter_mm, a.fill, a.restitution)
    t0 = time.perf_counter()
    sb = B.prepare_speeds(spec, rpms, [x])
    prep = sb.template
    case = {"design": x, "rpms": rpms, "seeds": a.seeds, "slots": prep.model.n,
            "pair_slots": int(prep.pairs.idx.shape[1]), "dt_s": float(prep.model.dt),
            "rebuild_every": prep.model.rebuild_every,
            "steps": (prep.settle_blocks + prep.meas_blocks) * prep.model.rebuild_every,
            "hole_depth_mm": a.hole_depth_mm, "excitation": "sine", "prepare_s": time.perf_counter() - t0}
    print(json.dumps({"case": case}), flush=True)
    rows = {}
    xj = jnp.asarray(x)
    fn = D.jitted_ensemble(prep)
    _, _, comp = _twice(lambda: fn(sb.preps[0], xj))
    best = []
    for _ in range(REPEATS):
        t1 = time.perf_counter()
        loop_vals = [np.asarray(jax.block_until_ready(fn(p, xj))[0]) for p in sb.preps]
        best.append(time.perf_counter() - t1)
    rows["loop"] = {"run_s": min(best), "compile_s": comp, "compilations": 1}
    print(json.dumps({"loop": rows["loop"]}), flush=True)
    variants = [("batch_auto", "auto")] + ([] if "vmap" in skip else [("batch_vmap_all", 10**9)])
    for name, ch in variants:
        ev, run, comp = _twice(lambda ch=ch: B.evaluate_speeds(spec, rpms, *x, batch=sb, devices=1, chunk=ch))
        rows[name] = {"run_s": run, "compile_s": comp, "chunk": ev.chunk, "compilations": 1,
                      "speedup_vs_loop": rows["loop"]["run_s"] / run,
                      "max_rel_diff_vs_loop": float(np.max(np.abs(ev.per_seed_J - np.array(loop_vals))
                                                           / np.abs(np.array(loop_vals))))}
        print(json.dumps({name: rows[name]}), flush=True)
    if "sharded" not in skip:
        sh = _sharded(a)
        if "run_s" in sh:
            sh["speedup_vs_loop"] = rows["loop"]["run_s"] / sh["run_s"]
            sh["max_rel_diff_vs_loop"] = float(np.max(np.abs(np.array(sh.pop("per_seed_J")) - np.array(loop_vals))
                                                      / np.abs(np.array(loop_vals))))
        rows["batch_sharded_2cpu"] = sh
        print(json.dumps({"batch_sharded_2cpu": sh}), flush=True)
    grads = {}
    if "memory" not in skip:
        p0 = sb.preps[0]._replace(model=jax.tree.map(lambda leaf: leaf[-1], sb.models))  # fastest speed
        pos0, ang0 = prep.pos[0], prep.angles[0]

        p_nat = p0._replace(backend=resolve_backend(p0.model, tangent="native"))

        def value(e, ck=False, prep=p0):
            return D.member_dissipation(D.neutral(prep), xj.at[2].set(e), pos0, ang0, ck).dissipated

        def design_value(x3):  # d (mm), fill, e: the whole design gradient in one jacfwd
            return D.member_dissipation(D.neutral(p_nat), xj.at[:3].set(x3), pos0, ang0, False).dissipated

        progs = {
            "forward_run": jax.jit(lambda e: value(e)),
            "jvp": jax.jit(lambda e: jax.jvp(value, (e,), (jnp.ones_like(e),))),
            "jvp_native_tangent": jax.jit(lambda e: jax.jvp(lambda q: value(q, prep=p_nat), (e,),
                                                            (jnp.ones_like(e),))),
            "jacfwd_3_design_variables_native": jax.jit(
                lambda e: jax.jacfwd(design_value)(xj[:3].at[2].set(e))),
            "value_and_3_design_variables_native": jax.jit(  # the forward estimator's pass
                lambda e: jax.vmap(lambda t: jax.jvp(design_value, (xj[:3].at[2].set(e),), (t,)),
                                   out_axes=(None, 0))(jnp.eye(3, dtype=xj.dtype))),
        }
        if "reverse" not in skip:
            progs["reverse_checkpointed"] = jax.jit(jax.value_and_grad(lambda e: value(e, True)))
            progs["reverse_no_checkpoint"] = jax.jit(jax.value_and_grad(lambda e: value(e, False)))
        e0 = jnp.asarray(a.restitution)
        for name, f in progs.items():
            t1 = time.perf_counter()
            c = f.lower(e0).compile()
            comp = time.perf_counter() - t1
            mem = _memory(c)
            out, run, _ = _twice(lambda c=c: c(e0), repeats=a.grad_repeats)
            grads[name] = {"run_s": run, "compile_s": comp, "memory": mem,
                           "value_or_grad": [float(x) for v in jax.tree.leaves(out) for x in np.ravel(v)]}
            print(json.dumps({name: grads[name]}), flush=True)
        base = grads["forward_run"]["run_s"]
        for g in grads.values():
            g["cost_vs_forward"] = g["run_s"] / base
    out = {"case": case, "throughput": rows, "gradient_one_member": grads,
           "machine": platform.platform(), "cpus": os.cpu_count(), "jax": jax.__version__,
           "backend": jax.default_backend(), "wall_s": time.perf_counter() - t0}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
