"""The one table of the Python/C++ contract of the native kernel.

Every position the two sides must agree on is named here once: the contact-parameter vector, the
block's extra parameters, the scalar block of the state, the force columns, the sums a contact
pass returns, the law / Coulomb / frame switches and the floating inputs and outputs of the block
and its tangent. :func:`header` turns the table into ``gearpd_layout.h``, which the build writes
next to the sources and ``contacts.cc`` includes, so the C++ side never spells a position itself.
"""

from __future__ import annotations

#: The contact-parameter vector (``par`` of Contacts, the first slots of Block's): name → C++.
PARAMS = {"e_pp": "kEpp", "g_pp": "kGpp", "kt_pp": "kKtpp", "e_pw": "kEpw", "g_pw": "kGpw",
          "kt_pw": "kKtpw", "beta": "kBeta", "mu": "kMu", "mu_roll": "kMuRoll", "dt": "kDt",
          "cavity_radius": "kCavR", "cavity_depth": "kCavDepth"}
#: Block's parameters after PARAMS.
BLOCK_PARAMS = {"gravity": "kGravity", "pitch_radius": "kPitch", "angle": "kAngle",
                "carrier_mass": "kCarM", "carrier_stiffness": "kCarK", "carrier_damping": "kCarC"}
#: The scalar state of a block: time, carrier, stored energies and the energy ledger.
SCALARS = {"t": "sT", "z": "sZ", "zdot": "sZdot", "zddot": "sZddot", "u_n": "sUn", "u_t": "sUt",
           "dissip_normal": "sDn", "dissip_tangential": "sDt", "dissip_rolling": "sDr",
           "work_body": "sWbody", "carrier_a2": "sA2", "max_overlap_ratio": "sMaxOv"}
#: Per-particle force rows, 3 columns each: Contacts returns the first CONTACT_FORCES, a block
#: carries all of them.
FORCES = ("f_el", "f_nd", "f_t", "tq_t", "tq_roll", "f_body", "tq_body")
CONTACT_FORCES = 5
#: What one contact pass sums over a member: floating and integer.
SUMS = ("u_n", "u_t", "max_overlap_ratio", "wall_force_y")
COUNTS = ("new_pp", "new_pw")
#: Switches (FFI attributes): contact law by class name, Coulomb form, frame.
LAWS = {"HertzMindlin": 0, "LinearSpringDashpot": 1, "TabulatedSpringDashpot": 2}
COULOMB = {"trial": 0, "liggghts": 1}
FRAMES = {"full": 0, "paper": 1}
#: Block's floating inputs (the ones BlockJvp takes tangents of) and outputs, in call order.
BLOCK_FLOATS_IN = ("pos", "vel", "angvel", "forces", "radius", "mass", "inertia", "occupancy",
                   "xi", "path", "wall_xi", "scal", "par", "kin")
BLOCK_FLOATS_OUT = ("pos", "vel", "angvel", "forces", "xi", "path", "wall_xi", "scal")
#: The frame's kinematics table, one row per step: θ, ω, α and the hole's acceleration (3).
KIN_COLUMNS = ("theta", "omega", "alpha", "ax", "ay", "az")


#: The FFI handlers' signatures: (name, element type) of each argument and result, in call order
#: ("T" the floating type of the instance, "S32", "PRED"), and the attributes (name, C++ type).
#: The build generates each handler's binding from them.
_LAW_ATTRS = (("law", "int32_t"), ("rolling", "int32_t"), ("eps_overlap", "double"),
              ("eps_friction", "double"), ("coulomb", "int32_t"))
_BLOCK_ARGS = (("pos", "T"), ("vel", "T"), ("angvel", "T"), ("forces", "T"), ("radius", "T"),
               ("mass", "T"), ("inertia", "T"), ("occupancy", "T"), ("idx", "S32"), ("xi", "T"),
               ("touching", "PRED"), ("path", "T"), ("wall_xi", "T"), ("wall_touching", "PRED"),
               ("scal", "T"), ("counts", "S32"), ("par", "T"), ("kin", "T"))
_BLOCK_RETS = (("pos", "T"), ("vel", "T"), ("angvel", "T"), ("forces", "T"), ("xi", "T"),
               ("touching", "PRED"), ("path", "T"), ("wall_xi", "T"), ("wall_touching", "PRED"),
               ("scal", "T"), ("counts", "S32"))
HANDLERS: dict[str, dict] = {
    "Contacts": dict(
        args=(("pos", "T"), ("vel", "T"), ("angvel", "T"), ("radius", "T"), ("mass", "T"),
              ("inertia", "T"), ("occupancy", "T"), ("idx", "S32"), ("xi", "T"),
              ("touching", "PRED"), ("wall_xi", "T"), ("wall_touching", "PRED"), ("par", "T")),
        rets=(("forces", "T"), ("xi", "T"), ("touching", "PRED"), ("wall_xi", "T"),
              ("wall_touching", "PRED"), ("sums", "T"), ("counts", "S32")),
        attrs=_LAW_ATTRS),
    "Block": dict(args=_BLOCK_ARGS, rets=_BLOCK_RETS,
                  attrs=(*_LAW_ATTRS, ("frame", "int32_t"), ("carrier", "int32_t"),
                         ("weighted", "int32_t"))),
    # Block's arguments, then the tangents of its floating inputs (RemainingArgs); Block's
    # results, then the tangents of its floating outputs
    "BlockJvp": dict(args=_BLOCK_ARGS, remaining=True,
                     rets=(*_BLOCK_RETS, *((f"d_{n}", "T") for n in BLOCK_FLOATS_OUT)),
                     attrs=(*_LAW_ATTRS, ("frame", "int32_t"), ("carrier", "int32_t"),
                            ("weighted", "int32_t"))),
    "Rebuild": dict(args=(("pos", "T"), ("old_key", "S32"), ("cutoff", "T"), ("keep", "PRED")),
                    rets=(("idx", "S32"), ("key", "S32"), ("src", "S32"), ("overflow", "PRED")),
                    attrs=()),
}


def _binding(name: str, spec: dict) -> str:
    buf = {"T": "ffi::Buffer<DT>", "S32": "ffi::Buffer<ffi::S32>", "PRED": "ffi::Buffer<ffi::PRED>"}
    parts = [f".Arg<{buf[k]}>()  /* {n} */" for n, k in spec["args"]]
    if spec.get("remaining"):
        parts.append(".RemainingArgs()")
    parts += [f".Ret<{buf[k]}>()  /* {n} */" for n, k in spec["rets"]]
    parts += [f'.Attr<{c}>("{n}")' for n, c in spec["attrs"]]
    macro = f"GEARPD_BIND_{name.upper()}"
    return f"#define {macro}(DT) ffi::Ffi::Bind() \\\n    " + " \\\n    ".join(parts)


def force_columns(name: str) -> slice:
    """The three columns of force row ``name`` in a (N, 3 len(FORCES)) block."""
    k = FORCES.index(name)
    return slice(3 * k, 3 * k + 3)


def slot(table, name: str) -> int:
    """Position of ``name`` in ``table`` (PARAMS, BLOCK_PARAMS after PARAMS, SCALARS, …)."""
    if table is BLOCK_PARAMS:
        return len(PARAMS) + list(BLOCK_PARAMS).index(name)
    return list(table).index(name)


def _enum(names, first: str | None = None, count: str | None = None) -> str:
    items = list(names)
    if first is not None:
        items[0] = f"{items[0]} = {first}"
    if count is not None:
        items.append(count)
    return "enum { " + ", ".join(items) + " };"


def header() -> str:
    """``gearpd_layout.h``: the table above as C++ constants."""
    jvp_outs = ", ".join(str(BLOCK_FLOATS_IN.index(n)) for n in BLOCK_FLOATS_OUT)
    lines = [
        "// Generated from gearpd_jax/engine/layout.py by the build: do not edit.",
        "#pragma once",
        "namespace {",
        _enum(PARAMS.values(), count="kNPar"),
        _enum(BLOCK_PARAMS.values(), first="kNPar", count="kNBlockPar"),
        _enum(SCALARS.values(), count="kNScal"),
        f"constexpr int kForceCols = {3 * len(FORCES)};  // {', '.join(FORCES)}",
        f"constexpr int kContactCols = {3 * CONTACT_FORCES};  // {', '.join(FORCES[:CONTACT_FORCES])}",
        _enum([f"kCol_{n}" for n in FORCES]).replace("kCol_", "kCol_") + "  // row index; columns 3 × it",
        f"constexpr int kNSums = {len(SUMS)};  // {', '.join(SUMS)}",
        _enum([f"kSum_{n}" for n in SUMS]),
        f"constexpr int kNCounts = {len(COUNTS)};  // {', '.join(COUNTS)}",
        _enum([f"kCount_{n}" for n in COUNTS]),
        _enum([f"kLaw_{k} = {v}" for k, v in LAWS.items()]),
        _enum([f"kCoulomb_{k} = {v}" for k, v in COULOMB.items()]),
        _enum([f"kFrame_{k} = {v}" for k, v in FRAMES.items()]),
        f"constexpr int kNBlockFloatsIn = {len(BLOCK_FLOATS_IN)};  // {', '.join(BLOCK_FLOATS_IN)}",
        f"constexpr int kNBlockFloatsOut = {len(BLOCK_FLOATS_OUT)};  // {', '.join(BLOCK_FLOATS_OUT)}",
        f"constexpr int kJvpOuts[kNBlockFloatsOut] = {{{jvp_outs}}};  // outputs among the inputs",
        f"constexpr int kKinCols = {len(KIN_COLUMNS)};  // {', '.join(KIN_COLUMNS)}",
        "}  // namespace",
        "",
        "// The FFI bindings of the handlers (HANDLERS), one macro each.",
        *(_binding(name, spec) for name, spec in HANDLERS.items()),
        "",
    ]
    return "\n".join(lines)
