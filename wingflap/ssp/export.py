"""SSP 1.0 export of a scenario: ``wingflap export-ssp SCENARIO -o system.ssp``.

Writes one run of a scenario as a System Structure and Parameterization (SSP 1.0)
archive: a zip holding ``SystemStructure.ssd`` (components, connectors, connections,
parameter values, default experiment) and ``resources/<Model>.fmu``. Other tools run
it; the test suite runs it in libcosim (libcosimpy) and in ecos (ecospy) and holds
both to ``wingflap run`` in its Jacobi mode.

The package by job: ``ssd`` the SSD writer and the archive (its dialect), ``parameters``
the parameter sets (the one named set libcosim and ecos both apply, and why),
``libcosim`` and ``ecos`` the runners, this module the scenario -> system translation.
The names of all of them are importable from here. The command line is wingflap.cli.ssp.

What SSP cannot carry, and what the export does about it (``notes``: printed by
``wingflap export-ssp`` as ``note: ...`` lines, warned as :class:`SspNote` by
:func:`export_ssp`):
- FMI input derivatives (``derivative = ...``): dropped, with a note (the
  receiver then holds the value over each step: an O(step) change);
- a Gauss-Seidel order: a fixed-step SSP master such as libcosim or ecos exchanges
  values once per macro step (Jacobi: every FMU steps from t_n with the others'
  outputs at t_n); a note says so;
- per-FMU steps: the OSP annotation osp:StepSizeHint, which libcosim honours and
  plain SSP 1.0 tools and ecos 0.7 ignore (a note says so);
- multi-rate exchange between two FMUs whose ratios do not divide one another:
  libcosim transfers S -> R only every lcm(r_S, r_R) base steps, the master at
  every step of R; a note names the connection;
- a computational delay (``delay = N``): neither SSP 1.0 nor libcosim can
  express it, and without it the exported system is a different closed loop
  (one sample of delay at 200 Hz is ~0.7 rad of phase at the flap mode), so the
  export refuses it (SspError) unless asked to drop it (``drop_delays=True``,
  ``--drop-delays``), which a note then records.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from wingflap.ssp.ecos import load_ecos, run_ssp_ecos  # noqa: F401  (re-exported)
from wingflap.ssp.libcosim import load_libcosim, run_ssp_libcosim  # noqa: F401
from wingflap.ssp.parameters import PARAMETER_SET, parameter_sets, value_text  # noqa: F401
from wingflap.ssp.ssd import (  # noqa: F401
    NSMAP,
    OSP_NS,
    SSC_NS,
    SSD_NS,
    SSV_NS,
    Component,
    Connection,
    SspError,
    SspNote,
    System,
    default_experiment,
    fmu_variables,
    ssd_xml,
    to_nanoseconds,
    write_ssp,
)

# ------------------------------------------------------------- scenarios


class VariantChoiceError(SspError):
    """A scenario with several runs and no (or no such) --variant: a usage error."""


def pick_variant(scenario, variant=None):
    """One concrete run of a scenario: by its label (or index) when it has several."""
    runs = scenario.variants()
    if variant is None:
        if len(runs) == 1:
            return runs[0]
        labels = "; ".join(f"[{i}] {r.label!r}" for i, r in enumerate(runs))
        raise VariantChoiceError(
            f"{scenario.file}: {len(runs)} runs (cases x sweep); choose one with --variant LABEL or INDEX: {labels}"
        )
    if isinstance(variant, int) or (isinstance(variant, str) and variant.isdigit()):
        i = int(variant)
        if not 0 <= i < len(runs):
            raise VariantChoiceError(f"{scenario.file}: variant index {i} out of range 0..{len(runs) - 1}")
        return runs[i]
    for r in runs:
        if r.label == variant:
            return r
    import difflib

    near = difflib.get_close_matches(variant, [r.label for r in runs], n=3, cutoff=0.3)
    raise VariantChoiceError(
        f"{scenario.file}: no run labelled {variant!r}" + (f"; closest: {', '.join(map(repr, near))}" if near else "")
    )


def system_from_scenario(scenario, variant=None, drop_delays: bool = False) -> tuple:
    """(System, notes) for one concrete run of a scenario (wingflap.cosim.scenario.Scenario).

    Parameters are the SI values the master sets (shared [parameters], per-FMU
    tables, case and sweep values, "k V_F" and unit strings resolved by the
    Scenario); per-FMU communication steps become osp:StepSizeHint annotations.
    notes lists what SSP cannot carry (see the module docstring): derivative
    connections (dropped), a Gauss-Seidel order, multi-rate exchanges libcosim
    times differently, and, with drop_delays, the dropped delays. A delayed
    connection without drop_delays is an SspError.
    """
    sc = pick_variant(scenario, variant)
    fmi3 = [k for k, i in sc.fmus.items() if i.model.is_fmi3]
    if fmi3:
        raise SspError(
            f"{sc.file}: {', '.join(fmi3)} {'is an FMI 3.0 FMU' if len(fmi3) == 1 else 'are FMI 3.0 FMUs'}; "
            "libcosim (the SSP runner here) loads FMI 1.0 and 2.0 only: export the FMI 2.0 "
            'flavour (flavour = "native")'
        )
    steps = {h for _, h in sc.segments}
    if len(steps) != 1:
        raise SspError(
            f"{sc.file}: master.steps has {len(steps)} different step sizes; an SSP "
            "fixed-step experiment has one (export a scenario with a single step)"
        )
    base = float(steps.pop())
    notes = []
    delayed = [c for c in sc.connections if c.delay]
    if delayed and not drop_delays:
        raise SspError(
            f"{sc.file}: "
            + ", ".join(f"{c.source} -> {c.target} has delay = {c.delay}" for c in delayed)
            + ": SSP 1.0 (and libcosim) cannot express a computational delay, and without it "
            "the archive would describe a different closed loop; export a variant without "
            "delays, or drop them knowingly (--drop-delays)"
        )
    if delayed:
        notes.append(
            "computational delays dropped (SSP has none): "
            + ", ".join(f"{c.source} -> {c.target} (delay {c.delay})" for c in delayed)
        )
    derivs = [c for c in sc.connections if c.derivative]
    if derivs:
        notes.append(
            "derivative connections dropped (SSP 1.0 has no input derivatives): "
            + ", ".join(f"{c.derivative} for {c.target}" for c in derivs)
        )
    if sc.algorithm != "jacobi" and sc.connections:
        notes.append(
            f"the scenario's master runs {sc.algorithm}; libcosim's fixed-step master "
            'is Jacobi (compare with [master] algorithm = "jacobi")'
        )
    ratio = {name: inst.ratio(base) for name, inst in sc.fmus.items()}
    if any(r > 1 for r in ratio.values()):
        notes.append(
            "per-FMU steps written as the OSP annotation osp:StepSizeHint ("
            + ", ".join(f"{n}: {sc.fmus[n].step:g} s" for n, r in ratio.items() if r > 1)
            + "); libcosim honours it, plain SSP 1.0 tools and ecos 0.7 ignore it and step "
            "every component at the base step"
        )
    odd = [c for c in sc.connections if max(ratio[c.src[0]], ratio[c.dst[0]]) % min(ratio[c.src[0]], ratio[c.dst[0]])]
    if odd:
        notes.append(
            "libcosim exchanges a connection only every lcm of its two FMUs' ratios, the master at "
            "every step of the receiver; they differ for "
            + ", ".join(f"{c.source} -> {c.target} (ratios {ratio[c.src[0]]}, {ratio[c.dst[0]]})" for c in odd)
        )
    components = tuple(
        Component(name, Path(inst.path), dict(inst.parameters), float(inst.step) if ratio[name] > 1 else None)
        for name, inst in sc.fmus.items()
    )
    connections = tuple(Connection(*c.src, *c.dst) for c in sc.connections)
    desc = sc.description + (f" [{sc.label}]" if sc.label else "")
    system = System(
        name=sc.name,
        components=components,
        connections=connections,
        start=float(sc.start),
        stop=float(sc.stop),
        step=base,
        description=desc.strip(),
    )
    return system, notes


def export_ssp(scenario, path, variant=None, drop_delays: bool = False) -> Path:
    """Write one run of a scenario (a Scenario or a scenario file) as an SSP archive;
    what it cannot carry is warned as SspNote (see system_from_scenario)."""
    if isinstance(scenario, (str, os.PathLike)):
        from wingflap.cosim import scenario as _scenario

        scenario = _scenario.load(scenario)
    system, notes = system_from_scenario(scenario, variant, drop_delays=drop_delays)
    out = write_ssp(system, Path(path))
    for note in notes:
        warnings.warn(f"{Path(path).name}: {note}", SspNote, stacklevel=2)
    return out
