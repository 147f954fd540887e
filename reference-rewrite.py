# ruff: noqa: E501
"""One-off: rewrite references that point outside the repository (issue 15, item 1).

Run from the repository root: ``python reference-rewrite.py [--apply]``. Without --apply it
prints the list "file:line: old -> new". Works on any tree (it finds text, not paths), so
it can run after the layout moved the modules. Removed once applied.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
GLOBS = ("README.md", "docs/**/*.md", "twin/**/*.py", "twin/**/*.toml", "twin/**/*.xml",
         "scripts/**/*.py", "tests/**/*.py", "models/**/*.xml")
SKIP = {"tests/test_docs_references.py"}

# 1. exact text, in the order given (first the ones regexes below would mangle)
PAIRS: list[tuple[str, str]] = [
    # --- user-facing text: the full anchor -------------------------------------------
    ('"asymmetric, K/F·F != 150·J; ERRATA 5), so MuJoCo cannot represent it; use "',
     '"asymmetric, K/F·F != 150·J; see docs/errata.md#e5), so MuJoCo cannot represent it; "'
     '\n            "use "'),
    ('"printed matrices are not eq. (3) with Table 1 (ERRATA 5)"',
     '"printed matrices are not eq. (3) with Table 1 (docs/errata.md#e5)"'),
    ('reason="the parallel-axis theorem needs F >= M·l² (ERRATA 6)"',
     'reason="the parallel-axis theorem needs F >= M·l² (docs/errata.md#e6)"'),
    ('reason="the motor must supply the gravity torque at the target (ERRATA 6)"',
     'reason="the motor must supply the gravity torque at the target (docs/errata.md#e6)"'),
    ('"σ̂2 ≡ 0, the observer is blind (ERRATA 12)"',
     '"σ̂2 ≡ 0, the observer is blind (docs/errata.md#e12)"'),
    ('"exist (the printed V3 makes V3 B* = 0, ERRATA 18-20)"',
     '"exist (the printed V3 makes V3 B* = 0; docs/errata.md#e18 to #e20)"'),
    ('assert "ERRATA 5" in err[0]', 'assert "docs/errata.md#e5" in err[0]'),
    ('match=r"physical plant .*ERRATA 5"', 'match=r"physical plant .*docs/errata.md#e5"'),
    ('match=r"must be given a physical plant.*ERRATA 5"',
     'match=r"must be given a physical plant.*docs/errata.md#e5"'),
    # --- more verdict reasons name their errata entry ---------------------------------------
    ('                      "shown for reference"),',
     '                      "shown for reference; docs/errata.md#e21"),'),
    ('            reason="vertex 2 of (16) contains sym(A* Q1 + B* V2) + Q1 < 0, i.e. A*+B*G1 Hurwitz",',
     '            reason=("vertex 2 of (16) contains sym(A* Q1 + B* V2) + Q1 < 0, i.e. A*+B*G1 "\n'
     '                    "Hurwitz; docs/errata.md#e21"),'),
    ('                        "and Table 1\'s, gravity as printed and off"),',
     '                        "and Table 1\'s, gravity as printed and off; docs/errata.md#e21, "\n'
     '                        "#e22"),'),
    ('                        f"{DECAYED_SIGMA_RMS:g} V)"),',
     '                        f"{DECAYED_SIGMA_RMS:g} V); the printed L is blind, "\n'
     '                        "docs/errata.md#e12"),'),
    ('                        "engines"),',
     '                        "engines; docs/errata.md#e14, #e18, #e22, #e23"),'),
    ('                    f"{abs(float(np.dot(s.disturbance.M2, s.disturbance.eps0))):.3g}"),',
     '                    f"{abs(float(np.dot(s.disturbance.M2, s.disturbance.eps0))):.3g} "\n'
     '                    "(docs/errata.md#e16)"),'),
    ("and Table 1's physical consistency (ERRATA 5-6).",
     "and Table 1's consistency (errata E5-E6)."),
    # --- module docstrings -------------------------------------------------------------
    ('misprints are read as documented in\nthe project\'s ERRATA.',
     'misprints are read as documented in\ndocs/errata.md (cited as "errata E<n>").'),
    ('``paper/ERRATA.md`` (cited as "ERRATA n").',
     '``docs/errata.md`` (cited as "errata E<n>").'),
    ('With the ERRATA reading ε̂ = ξ - L χ̄', 'With the reading ε̂ = ξ - L χ̄ (errata E11)'),
    ('Yi, IEEE Access (shared paper/paper.md), read as in paper/ERRATA.md items 1-6.',
     'Yi, IEEE Access, read as in docs/errata.md, errata E1-E6.'),
    ('Zhou, Lin, Yi (IEEE\nAccess, shared ``paper/paper.md``)', 'Zhou, Lin, Yi (IEEE\nAccess)'),
    ('(ERRATA: "an LQR-designed K with a non-blind\n    observer ... tracks" on the default plant)',
     '(an LQR-designed K with a non-blind\n    observer tracks on the default plant)'),
    ('    # ERRATA measured the input saturated > 99 % of the time with the printed gains; the',
     '    # the reproduction report measures the input saturated > 99 % of the time with the\n'
     '    # printed gains (errata E21); the'),
    # --- outside reports, prototype, FACTS -------------------------------------------------
    ('``optimal_inaccurate`` (measured in the prototype).',
     '``optimal_inaccurate`` (measured while the analysis was developed).'),
    ('Defaults are the working design of the synthesis report (§8);',
     'Defaults are the working design of docs/synthesis.md;'),
    ('tolerance (FACTS: strict LMIs need a margin above the solver tolerance).',
     'tolerance (strict LMIs need a margin above the solver tolerance).'),
    ('``"none"``. FACTS: physical units can give\n        inaccurate solves; the balanced scaling '
     'is the prototype\'s, measured to end\n        ``optimal`` for every case.',
     '``"none"``. Physical units can give\n        inaccurate solves; the balanced scaling was '
     'measured to end ``optimal`` for\n        every case.'),
    ('Default none: the report measured\n        them infeasible',
     'Default none: docs/synthesis.md measures\n        them infeasible'),
    ('(an exact congruence; FACTS: physical units can give inaccurate solves)',
     '(an exact congruence; physical units can give inaccurate solves)'),
    ('back-EMF current, so row 5 of A* is ~2400): the prototype\'s scaling for the analysis.',
     'back-EMF current, so row 5 of A* is ~2400): the analysis\'s first scaling.'),
    ('(the prototype found single scalings ending ``optimal_inaccurate`` for some cases)',
     '(single scalings were measured to end ``optimal_inaccurate`` for some cases)'),
    ('"""Necessary conditions of (16) (synthesis report §2.3), with their measured values.',
     '"""Necessary conditions of (16) (docs/synthesis.md, pre-checks), with their values.'),
    ('``n`` Python calls of ``mj_step`` (the anchor in FACTS.md).',
     '``n`` Python calls of ``mj_step`` (the limit every other row is compared with).'),
    ('    constraint (see the project FACTS).',
     '    constraint: one gave a torque 100x off.'),
    ('"""Module layering (STYLE.md): heavy dependencies stay at the edges."""',
     '"""Module layering: heavy dependencies stay at the edges."""'),
    # --- tracker issues ----------------------------------------------------------------
    ('# Rerun recording of a run (issue 5): ', '# Rerun recording of a run: '),
    ('# twin synthesize (issue 3: gain synthesis). Self-contained',
     '# twin synthesize (gain synthesis). Self-contained'),
    ('# twin crosscheck (issue 4, branch mujoco) -- self-contained',
     '# twin crosscheck -- self-contained'),
    ('# twin campaign (issue 8)', '# twin campaign'),
    ('# twin bench (issue 7, branch speed) -- self-contained', '# twin bench -- self-contained'),
    ('#: Acceptance levels of issue 7 (reported in bench.json, not enforced).',
     '#: Acceptance levels (reported in bench.json, not enforced).'),
    ('#: Issue 4 acceptance: max |Δq| at dt = 1e-4 s. [rad]',
     '#: Acceptance of the MuJoCo engine: max |Δq| at dt = 1e-4 s. [rad]'),
    ('#: Issue 4 acceptance: max |Δi_q| as a fraction',
     '#: Acceptance of the MuJoCo engine: max |Δi_q| as a fraction'),
    ('(reference vs mujoco): issue 4\'s numbers, max',
     '(reference vs mujoco): the engine\'s acceptance, max'),
    ('f"issue 4 acceptance, {POSITION_TOLERANCE:g} rad"',
     'f"acceptance of the MuJoCo engine, {POSITION_TOLERANCE:g} rad"'),
    ('f"issue 4 acceptance, 1 % of max |i_q| = {i_max:.4g} A"',
     'f"acceptance of the MuJoCo engine, 1 % of max |i_q| = {i_max:.4g} A"'),
    ('#: Issue 4 acceptance at dt = 1e-4:', '#: Acceptance of the MuJoCo engine at dt = 1e-4:'),
    ('"""Issue 4: the MuJoCo closed loop meets', '"""The MuJoCo closed loop meets'),
    ('of the same model (issue 4).', 'of the same model.'),
    ('RTF(closed) / RTF(bare). Gains: the LQR + observer design of ``tests/_designs.py`` '
     '(repeated\nhere so the script needs only the public API)',
     'RTF(closed) / RTF(bare). Gains: the LQR + observer design of the tests '
     '(``lqr_observer_gains``,\nrepeated here so the script needs only the public API)'),
    ('Target (issue 5): end-to-end ratio', 'Target: end-to-end ratio'),
    ('"""Gain synthesis (issue 3): verdicts', '"""Gain synthesis: verdicts'),
    ('#: Acceptance of issue 3: |y - y_d|', '#: Acceptance of the shipped gains: |y - y_d|'),
    ('#: Printed-V3 certificates measured by the independent prototype (min t s.t. (16) <= t I):',
     '#: Printed-V3 certificates of an independent implementation (min t s.t. (16) <= t I):'),
    ('#: Relative agreement asked of t*: the prototype\'s two scalings differed by 1.3e-3 (Table 1).',
     '#: Relative agreement asked of t*: its two scalings differed by 1.3e-3 (Table 1).'),
    ('= 5.94 (report 2.3);\n    # abs=1e-3: the report\'s values are printed to 3-4 digits',
     '= 5.94 (errata E20);\n    # abs=1e-3: docs/errata.md states the values to 3-4 digits'),
    ('the current loop stays stable (report §5)', 'the current loop stays stable'),
    ('by a measured factor (report §6: 8-17)', 'by a measured factor (docs/synthesis.md: 9-15)'),
    ('assert 1.0 < slab < 100.0  # report: 14.9 for the prototype\'s gains',
     'assert 1.0 < slab < 100.0  # docs/synthesis.md: 15.0 for the shipped ITW gains'),
    # --- WN is not noise (errata E9) ----------------------------------------------------
    ('# Sec. V, Model 3: white-noise-like (WN) disturbance, of Zhou, Lin, Yi (IEEE Access).',
     '# Sec. V, Model 3: the "white noise" (WN) disturbance of Zhou, Lin, Yi (IEEE Access). It is\n'
     '# not noise: with these numbers eq. (5) gives a decaying ~0.2 Hz oscillation (errata E9).'),
    ('description = "Model 3: white-noise-like (WN) disturbance"',
     'description = "Model 3: WN disturbance (\'white noise\' in the paper; a decaying ~0.2 Hz '
     'oscillation)"'),
    ('help="ah, itw, wn, none, step, sine, triangle, noise (signals use the "',
     'help="ah (attenuated harmonic), itw (irregular triangular wave), wn (the "\n'
     '                        "paper\'s \'white noise\': a decaying ~0.2 Hz oscillation), none, "\n'
     '                        "step, sine, triangle, noise (signals use the "'),
    # --- the torque convention where datasheet values are entered ------------------------
    ('    flux_linkage\n        Rotor flux linkage ψ. [Wb]\n    resistance\n        Stator resistance R_s. [Ω]\n'
     '    inductance\n        Stator inductance L_s. [H]',
     '    flux_linkage\n        Rotor flux linkage ψ. The motor torque is l_p·ψ·i_q as in eq. (1), without the\n'
     '        3/2 factor of the amplitude-invariant dq transform of most datasheets and drive tools:\n'
     '        a datasheet\'s ψ is used as it is, its R_s and L_s divided by 1.5\n'
     '        (docs/conventions.md). [Wb]\n'
     '    resistance\n        Stator resistance R_s, in that convention (a datasheet\'s value / 1.5). [Ω]\n'
     '    inductance\n        Stator inductance L_s, in that convention (a datasheet\'s value / 1.5). [H]'),
    # --- README and docs -------------------------------------------------------------------
    ('writes `bench.json`; numbers on a loaded 2-core machine\nare in the closing notes of issue 7.',
     'writes `bench.json` (run it to get the numbers of your machine).'),
    ('(see `shared/paper/ERRATA.md` and the\nreproduction report)',
     '(see [docs/errata.md](docs/errata.md), one entry per\nmisprint or gap, and the reproduction '
     'report [docs/reproduction/report.md](docs/reproduction/report.md))'),
    ('with the readings of `paper/ERRATA.md` items 10-20.',
     'with the readings of [errata E10-E20](errata.md#e10).'),
    ('< 0 (ERRATA 20).', '< 0 ([errata E20](errata.md#e20)).'),
    ('**Comparison with the prototype.** The gains are close to the prototype\'s, but not equal to\n'
     'them (REPORT §5). The final step\'s optimum is not unique, because t sits on its floor.\n'
     'Interior-point methods return the centre of that face, and the prototype carried redundant\n'
     'Q1 ⪰ 1e-6 I constraints that move this centre. Both points pass every acceptance test.',
     '**The optimum is not unique.** The final step\'s t sits on its floor, so the solutions form a\n'
     'face, and interior-point methods return its centre. Redundant constraints move that centre:\n'
     'an independent implementation with extra Q1 ⪰ 1e-6 I constraints found gains close to the\n'
     'shipped ones but not equal to them. Both points pass every acceptance test.'),
]

# 2. patterns, applied after the pairs
REGEXES: list[tuple[re.Pattern, str]] = [
    (re.compile(r" \(shared ``paper/paper\.md``\)"), ""),
    (re.compile(r"``paper/ERRATA\.md`` items (\d+)-(\d+)"), r"``docs/errata.md``, errata E\1-E\2"),
    (re.compile(r"``paper/ERRATA\.md``"), "``docs/errata.md``"),
    (re.compile(r'\(cited as(\s+)"ERRATA n"\)'), r'(cited as\1"errata E<n>")'),
    (re.compile(r'``docs/errata\.md``(\s+)items (\d+)-(\d+) \("ERRATA n"\)'),
     r"``docs/errata.md``,\1errata E\2-E\3"),
    (re.compile(r'``docs/errata\.md``(\s+)items (\d+)-(\d+)'), r"``docs/errata.md``,\1errata E\2-E\3"),
    (re.compile(r'\(\s*"ERRATA n"\s*\)'), '("errata E<n>")'),
    (re.compile(r" \((?:[Ii]ssue \d+)(?:[,:][^)\n]*)?\)"), ""),
    (re.compile(r"ERRATA (\d+)-(\d+)"), r"errata E\1-E\2"),
    (re.compile(r"ERRATA (\d+)"), r"errata E\1"),
]


# 3. (--modules, Markdown only) old module names and paths -> the layout's
MODULES = [
    ("twin.engines.mujoco", "twin.plant.engines.mujoco"),
    ("twin.engines.reference", "twin.plant.engines.reference"),
    ("twin.engines.native", "twin.plant.engines.native"),
    ("twin.engines", "twin.plant.engines"),
    ("twin.params", "twin.config"),
    ("twin.model", "twin.plant.model"),
    ("twin.disturbance", "twin.plant.disturbance"),
    ("twin.observer", "twin.control.observer"),
    ("twin.controller", "twin.control.controller"),
    ("twin.gains", "twin.control.gains"),
    ("twin.baselines", "twin.control.baselines"),
    ("twin.synthesis", "twin.control.synthesis"),
    ("twin.simulate", "twin.sim.simulate"),
    ("twin.fast", "twin.sim.fast"),
    ("twin.kernels", "twin.sim.kernels"),
    ("twin.metrics", "twin.sim.metrics"),
    ("twin.plotting", "twin.io.figures"),
    ("twin.progress", "twin.io.progress"),
    ("twin.recording", "twin.io.recording"),
    ("twin.sidecar", "twin.io.sidecar"),
    ("twin.crosscheck", "twin.studies.crosscheck"),
    ("twin.reproduce", "twin.studies.reproduce"),
    ("twin.campaign", "twin.studies.campaign"),
    ("twin.bench", "twin.studies.bench"),
]
PATHS = [
    ("twin/engines/", "twin/plant/engines/"),
    ("twin/scenarios/", "twin/config/scenarios/"),
    ("twin/data/", "twin/control/data/"),
    ("twin/campaigns/", "twin/studies/campaigns/"),
    ("twin/params.py", "twin/config/"),
    ("twin/model.py", "twin/plant/model.py"),
    ("twin/disturbance.py", "twin/plant/disturbance.py"),
    ("twin/observer.py", "twin/control/observer.py"),
    ("twin/controller.py", "twin/control/controller.py"),
    ("twin/gains.py", "twin/control/gains.py"),
    ("twin/baselines.py", "twin/control/baselines.py"),
    ("twin/synthesis.py", "twin/control/synthesis/"),
    ("twin/simulate.py", "twin/sim/simulate.py"),
    ("twin/fast.py", "twin/sim/fast.py"),
    ("twin/kernels.py", "twin/sim/kernels.py"),
    ("twin/metrics.py", "twin/sim/metrics.py"),
    ("twin/plotting.py", "twin/io/figures.py"),
    ("twin/progress.py", "twin/io/progress.py"),
    ("twin/recording.py", "twin/io/recording.py"),
    ("twin/sidecar.py", "twin/io/sidecar.py"),
    ("twin/crosscheck.py", "twin/studies/crosscheck.py"),
    ("twin/reproduce.py", "twin/studies/reproduce.py"),
    ("twin/campaign.py", "twin/studies/campaign/"),
    ("twin/bench.py", "twin/studies/bench.py"),
]
if "--modules" in sys.argv:
    PAIRS = []
    REGEXES = ([(re.compile(rf"(?<![\w.]){re.escape(a)}(?![\w])"), b) for a, b in MODULES]
               + [(re.compile(rf"(?<![\w./-]){re.escape(a)}"), b) for a, b in PATHS])
    GLOBS = ("README.md", "docs/**/*.md")


def files() -> list[Path]:
    out = set()
    only = [a for a in sys.argv[1:] if not a.startswith("--")]
    for g in only or GLOBS:
        out.update(p for p in ROOT.glob(g) if p.is_file() and not p.is_symlink())
    return sorted(p for p in out if p.relative_to(ROOT).as_posix() not in SKIP)


def main(apply: bool) -> int:
    texts = {p: p.read_text(encoding="utf-8") for p in files()}
    new = dict(texts)
    missing = []
    for old, rep in PAIRS:
        hits = [p for p, t in new.items() if old in t]
        if not hits:
            missing.append(old)
        for p in hits:
            new[p] = new[p].replace(old, rep)
    for pat, rep in REGEXES:
        for p in new:
            new[p] = pat.sub(rep, new[p])
    n = 0
    for p in sorted(new):
        if new[p] == texts[p]:
            continue
        old_lines, new_lines = texts[p].splitlines(), new[p].splitlines()
        import difflib
        for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, old_lines, new_lines).get_opcodes():
            if tag == "equal":
                continue
            n += 1
            rel = p.relative_to(ROOT).as_posix()
            print(f"{rel}:{i1 + 1}: " + " / ".join(s.strip() for s in old_lines[i1:i2]))
            print("    -> " + " / ".join(s.strip() for s in new_lines[j1:j2]))
        if apply:
            p.write_text(new[p], encoding="utf-8")
    for m in missing:
        print("NOT FOUND:", m.splitlines()[0][:100], file=sys.stderr)
    print(f"{n} changes in {sum(new[p] != texts[p] for p in new)} files; "
          f"{len(missing)} pairs not found", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main("--apply" in sys.argv))
