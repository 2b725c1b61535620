"""The C writer: the prepared model becomes the model folder's ``model.c``, equations only (the FMI state
machine lives in ``fmus/framework``).

Takes the prepared model (and, after pre-pacing, the stored states of the last beat); gives the text of
``model.c``. The whole file is ``model.c.template`` beside this module, read as one
``string.Template``: each ``${slot}`` is filled by one small function below, the model's equations
(in Myokit's solvable order, only those the derivatives and outputs need) written by Myokit's ANSI C
expression writer.
"""

from __future__ import annotations

import math
from pathlib import Path
from string import Template

from .common import Prepared
from .units import conversion

TEMPLATE = Path(__file__).with_name("model.c.template")

# pace_at(): the stimulus at t, for a paced model and for one that is not
PACE_AT = """
/* The pacing: a stimulus of level stim_level for stim_duration at the start of each beat; beats start
 * at phase_offset + k T_period (pace_source 0) or when the master fires one (pace_source 1: t_stim). */
#define PACE_SOURCE (m->d.i[VR_pace_source - INTEGER_VR_BASE])
static double pace_at(const ModelInstance *m, double t)
{
    double t_local = fw_beat_time(t, PACE_SOURCE, P(T_period), P(phase_offset), P(t_stim), P(t_stim_prev));
    return t_local < P(stim_duration) ? P(stim_level) : 0.0;
}
"""
NO_PACE_AT = """
static double pace_at(const ModelInstance *m, double t)
{
    (void)m;
    (void)t;
    return 0.0;
}
"""
# model_outputs(): the normalised activation alpha of the torque law, from Ca (1 for a model without it)
ALPHA = """    {
        double span = P(Ca_systolic) - P(Ca_diastolic);
        double a = span > 0.0 ? (out[1] - P(Ca_diastolic)) / span : 0.0;
        alpha = a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a);
    }
    P(Ca) = out[1];
    P(alpha) = alpha;"""
NO_ALPHA = "    alpha = 1.0;"
# model_next_event_time(): the stimulus' edges
NEXT_EVENT = """    const double t = m->d.time, T = P(T_period), eps = 1e-12 * fmax(1.0, fabs(t));
    if (PACE_SOURCE == 1) {
        return fw_next_stimulus_event(t, P(t_stim), P(stim_duration));
    }
    const double beat = P(phase_offset) + floor((t - P(phase_offset)) / T) * T;
    if (beat + P(stim_duration) > t + eps) {
        return beat + P(stim_duration);
    }
    return beat + T;"""
NO_NEXT_EVENT = """    (void)m;
    return INFINITY;"""


def _c(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ("INFINITY" if x > 0 else "(-INFINITY)")


def _cname(var) -> str:
    return "v_" + var.qname().replace(".", "_")


def needed(prep: Prepared) -> set:
    """Every variable the derivatives, the outputs and the Rush-Larsen coefficients depend on."""
    import myokit

    todo = (
        list(prep.model.states()) + [prep.roles["tension"]] + [prep.roles[r] for r in ("calcium",) if r in prep.roles]
    )
    if prep.membrane_potential is not None:
        todo.append(prep.membrane_potential)
    for _, a, b in prep.rl.values():
        todo += [a, b]
    seen = set()
    inputs = {prep.roles["lambda"], prep.roles["dlambda_dt"]}
    while todo:
        v = todo.pop()
        if v in seen:
            continue
        seen.add(v)
        if v in inputs or v.binding() is not None:
            continue
        for ref in v.rhs().references():
            target = ref.var()
            if isinstance(ref, myokit.Derivative):
                target = ref.var()
            todo.append(target)
    return seen


def _limit_cycle(cycle: list | None, period: float | None) -> str:
    """LC_N, LC_PERIOD and LC_STATES: the stored states a joint starts from at its phase."""
    if not cycle:
        return "#define LC_N 0 /* no stored limit cycle */\n"
    rows = ",\n".join("    {" + ", ".join(_c(x) for x in row) + "}" for row in cycle)
    return (
        f"/* the states over the last pre-paced beat (or the free model's last cycle) of {period!r} s, at\n"
        " * k LC_PERIOD / LC_N (FMU units) */\n"
        f"#define LC_N {len(cycle)}\n#define LC_PERIOD {_c(period)}\n"
        f"static const double LC_STATES[LC_N][N_X] = {{\n{rows}\n}};\n"
    )


def _equations(prep: Prepared, index: dict) -> list[str]:
    """The body of evaluate(): the states read from x, then every needed equation in solvable order (the
    inputs, time, pacing and exposed parameters from the FMU's variables; the derivatives into dx)."""
    import myokit
    from myokit.formats.ansic import AnsiCExpressionWriter

    model = prep.model
    exposed = {e.var: e for e in prep.parameters}
    need = needed(prep)
    inputs = {prep.roles["lambda"]: "lambda", prep.roles["dlambda_dt"]: "dlambda_dt"}

    def lhs(e):
        if isinstance(e, myokit.Derivative):
            return f"d_{_cname(e.var())[2:]}"
        return _cname(e.var())

    w = AnsiCExpressionWriter()
    w.set_lhs_function(lhs)
    body = []
    for e in prep.states:
        if e.var in need:
            body.append(f"    const double {_cname(e.var)} = x[{index[e.var]}];")
            body.append(f"    (void){_cname(e.var)};")
    derivative_refs = set()
    for v in need:
        if v.binding() is None and v not in inputs:
            for ref in v.rhs().references():
                if isinstance(ref, myokit.Derivative):
                    derivative_refs.add(ref.var())
    for eqs in model.solvable_order().values():
        for eq in eqs:
            var = eq.lhs.var()
            if isinstance(eq.lhs, myokit.Derivative):
                code = w.ex(eq.rhs)
                if var in derivative_refs:
                    body.append(f"    const double {lhs(eq.lhs)} = {code};")
                    code = lhs(eq.lhs)
                body.append(f"    dx[{index[var]}] = {code}; /* dot({var.qname()}) */")
                continue
            if var not in need:
                continue
            if var in inputs:
                f = prep.role_factors[inputs[var]]
                body.append(f"    const double {_cname(var)} = P({inputs[var]}) * {_c(f)}; /* input */")
            elif var.binding() == "time":
                body.append(f"    const double {_cname(var)} = t * {_c(prep.time_factor)};")
            elif var.binding() == "pace":
                body.append(f"    const double {_cname(var)} = pace;")
            elif var.binding() is not None:
                body.append(f"    const double {_cname(var)} = 0.0; /* bound to {var.binding()} */")
            elif var in exposed:
                e = exposed[var]
                scale = "" if e.factor == 1.0 else f" * {_c(e.factor)}"
                body.append(f"    const double {_cname(var)} = P({e.name}){scale};")
            else:
                body.append(f"    const double {_cname(var)} = {w.ex(eq.rhs)};")
    return body


def _rush_larsen(prep: Prepared, index: dict) -> list[str]:
    """inf and tau of each gating variable (from its rates, or as the model gives them)."""
    lines = []
    for q, (form, a, b) in prep.rl.items():
        i = index[prep.model.get(q)]
        if form == "alpha_beta":
            lines.append(f"    inf[{i}] = {_cname(a)} / ({_cname(a)} + {_cname(b)});")
            lines.append(f"    tau[{i}] = 1.0 / ({_cname(a)} + {_cname(b)});")
        else:
            lines.append(f"    inf[{i}] = {_cname(a)};")
            lines.append(f"    tau[{i}] = {_cname(b)};")
    return lines


def _outputs(prep: Prepared) -> list[str]:
    """out[]: T_active [kPa], Ca [uM], V_m [mV] (0 where the model has none)."""
    ca = prep.roles.get("calcium")
    lines = [f"    out[0] = {_cname(prep.roles['tension'])} * {_c(prep.role_factors['tension'])}; /* T_active [kPa] */"]
    lines.append(
        f"    out[1] = {_cname(ca)} * {_c(prep.role_factors['calcium'])}; /* Ca [uM] */"
        if ca is not None
        else "    out[1] = 0.0;"
    )
    vm = prep.membrane_potential
    if vm is not None:
        f = conversion(vm.unit(), "mV") if vm.unit() is not None else 1.0
        lines.append(f"    out[2] = {_cname(vm)} * {_c(f or 1.0)}; /* V_m [mV] */")
    else:
        lines.append("    out[2] = 0.0;")
    return lines


def _checks(prep: Prepared) -> list[str]:
    """model_validate()'s checks of the parameters."""
    checks = [
        'FW_CHECK(P(dt_internal_max) > 0.0, dt_internal_max, "must be > 0");',
        'FW_CHECK(P(A_film) >= 0.0, A_film, "must be >= 0");',
        'FW_CHECK(P(moment_arm) >= 0.0, moment_arm, "must be >= 0");',
        'FW_CHECK(P(gamma_exp) >= 0.0, gamma_exp, "must be >= 0");',
    ]
    if prep.pacing:
        checks += [
            'FW_CHECK(P(stim_duration) > 0.0, stim_duration, "must be > 0");',
            'FW_CHECK(P(T_period) > P(stim_duration), T_period, "must be > stim_duration");',
            "if (PACE_SOURCE != 0 && PACE_SOURCE != 1) {",
            '        fw_log(m, FW_ERROR, "logStatusError", "invalid parameter pace_source = %d: must be 0 or 1",',
            "               (int)PACE_SOURCE);",
            "        problems++;",
            "    }",
        ]
    if "calcium" in prep.roles:
        checks.append('FW_CHECK(P(Ca_systolic) >= P(Ca_diastolic), Ca_systolic, "must be >= Ca_diastolic");')
    return checks


def render_model_c(prep: Prepared, name: str, cycle: list | None = None, period: float | None = None) -> str:
    """``model.c`` of the model folder; ``cycle``: the states at LIMIT_CYCLE_SAMPLES equal points of the
    last beat of ``period`` s, from which a joint starts at its phase."""
    states = list(prep.model.states())
    index = {x: i for i, x in enumerate(states)}
    paced = bool(prep.pacing)
    return Template(TEMPLATE.read_text()).substitute(
        name=name,
        source=prep.source.name,
        n_x=len(states),
        is_rl=", ".join("1" if x.qname() in prep.rl else "0" for x in states) or "0",
        state_factor=", ".join(_c(e.factor) for e in prep.states) or "1.0",
        time_factor=_c(prep.time_factor),
        limit_cycle=_limit_cycle(cycle, period),
        pace_at=PACE_AT if paced else NO_PACE_AT,
        equations="\n".join(_equations(prep, index)),
        rush_larsen="\n".join(_rush_larsen(prep, index)),
        outputs="\n".join(_outputs(prep)),
        alpha=ALPHA if "calcium" in prep.roles else NO_ALPHA,
        v_m="    P(V_m) = out[2];" if prep.membrane_potential is not None else "",
        checks="\n    ".join(_checks(prep)),
        # a free model starts on its stored cycle at any T_period; a paced one at the T_period it was pre-paced at
        on_cycle="1" if prep.pacing is None else "fabs(P(T_period) - LC_PERIOD) <= 1e-12 * LC_PERIOD",
        next_event=NEXT_EVENT if paced else NO_NEXT_EVENT,
    )
