"""Render verifications into a report directory: report.md, report.html, checks.json, figures.

The page is built once as a list of blocks (headings, paragraphs, tables, figures, formulas) and
written twice: as Markdown (figures linked as files, formulas as ``$$ LaTeX $$``, which GitHub
and most Markdown viewers typeset) and as a self-contained HTML page (figures embedded as base64
PNG, formulas as MathML, which browsers typeset natively: no script library, no network
request). The raw LaTeX of every formula stays available, collapsed in the page and in one
``.tex`` file per scenario, to paste into a paper. Apart from the ``generated`` line, the same
verifications give byte-identical files.
"""
from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from delaycons.analysis.claims import STATEMENTS, Verdict

from . import real_links, robustness
from .figures import FIGURES, draw_figures, encode
from .maths import Formula, formula, readable
from .verify import Verification

__all__ = ["CHECKS_JSON", "REPORT_HTML", "REPORT_MD", "checks_table_text", "render_report"]

REPORT_MD, REPORT_HTML, CHECKS_JSON, FIGURE_DIR = "report.md", "report.html", "checks.json", "figures"

_LEMMA1_ITEMS = {
    "simple_zero_eigenvalue": "1) zero is a simple eigenvalue",
    "other_eigenvalues_in_open_rhp": "1) the other eigenvalues have positive real parts",
    "ones_right_null_vector": "2) L 1 = 0",
    "gamma_left_null_vector": "3) gamma^T L = 0",
    "gamma_nonnegative_sums_to_one": "3) gamma >= 0, sum gamma = 1",
    "gamma_positive_exactly_at_roots": "3) gamma_i > 0 exactly at the roots",
}

#: Agents up to this many get the entries of G(p) as formulas.
G_ENTRIES_LIMIT = 6


# ------------------------------------------------------------------ blocks
@dataclass(frozen=True)
class _H:
    level: int
    text: str
    anchor: str = ""


@dataclass(frozen=True)
class _P:
    text: str


@dataclass(frozen=True)
class _Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    verdict_column: int | None = None
    cls: str = ""
    group_rows: tuple[int, ...] = ()      # rows that are group headings (one cell spanning the table)


@dataclass(frozen=True)
class _Fig:
    file: str          # relative path of the PNG (the SVG sits beside it)
    png: bytes
    caption: str
    alt: str


@dataclass(frozen=True)
class _Pre:
    label: str
    text: str


@dataclass(frozen=True)
class _Math:
    formulas: tuple[Formula, ...]
    caption: str = ""


@dataclass(frozen=True)
class _Latex:
    """The raw LaTeX of some formulas, collapsed in HTML, in a code block in Markdown."""

    label: str
    text: str
    file: str = ""


def _slug(name: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-").lower() or "scenario"
    slug, i = base, 2
    while slug in taken:
        slug, i = f"{base}-{i}", i + 1
    taken.add(slug)
    return slug


def _vec(x, digits=6) -> str:
    if x is None:
        return "—"
    return "[" + ", ".join(f"{v:.{digits}g}" for v in np.asarray(x, dtype=float).ravel()) + "]"


def _num(x, fmt=".4g") -> str:
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def _yes(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


_CHECK_HEADER = ("scenario", "claim", "path", "method", "measured", "required", "verdict", "what would decide")


def _summary_line(checks) -> str:
    counts = {v: sum(c.verdict is v for c in checks) for v in Verdict}
    parts = [f"{n} {v.value}" for v, n in counts.items() if n]
    return ", ".join(parts) if parts else "no checks"


def _checks_blocks(verifications) -> list:
    """The one checks table of the report, grouped by the paper's statement, with a summary line
    per statement above it."""
    out: list = []
    by_statement = {s: [(v, c) for v in verifications for c in v.checks if c.statement == s] for s in STATEMENTS}
    lines = []
    for statement, items in by_statement.items():
        if items:
            decide = sorted({c.decide for _, c in items if c.decide})
            extra = f" (to decide: {'; '.join(decide)})" if decide else ""
            lines.append(f"{statement}: {_summary_line([c for _, c in items])}{extra}.")
    out.append(_H(2, "Summary by statement of the paper", "summary"))
    for line in lines:
        out.append(_P(line))
    rows, groups = [], []
    for statement, items in by_statement.items():
        if not items:
            continue
        groups.append(len(rows))
        rows.append((f"{statement} — {_summary_line([c for _, c in items])}",) + ("",) * (len(_CHECK_HEADER) - 1))
        for v, c in items:
            rows.append((v.name, c.claim, c.path, c.method, c.detail, c.requirement, c.verdict.value, c.decide))
    out.append(_H(2, "Checks", "checks"))
    out.append(_Table(_CHECK_HEADER, tuple(rows), verdict_column=6, cls="checks", group_rows=tuple(groups)))
    return out


def _distinct_entries(G, p) -> list[tuple[str, object]]:
    """Distinct readable entries of G(p) with the positions that share them ("G_11 = G_22")."""
    seen: dict = {}
    order = []
    n = G.shape[0]
    for i in range(n):
        for j in range(n):
            expr = readable(G[i, j], p)
            key = sp.srepr(expr)
            if key not in seen:
                seen[key] = (expr, [])
                order.append(key)
            seen[key][1].append(f"G_{i + 1}{j + 1}")
    return [(" = ".join(seen[k][1]), seen[k][0]) for k in order]


def _symbolic_blocks(v: Verification, slug: str) -> tuple[list, str]:
    """Formulas of the symbolic model (MathML / $$) and the scenario's .tex file content."""
    out: list = []
    tex: list[str] = [f"% delaycons: formulas of scenario {v.name}", ""]
    if not v.symbolic:
        out.append(_P(v.symbolic_note or "Not formed."))
        return out, ""
    if v.symbolic_note:
        out.append(_P(v.symbolic_note))
    for which, sm in v.symbolic.items():
        what = "positions, G(p) = M(p)^{-1} of eq. (15)" if which == "w" else "observer, G_b(p) of eq. (4)"
        if v.leader:
            what += ", grounded by the leader (eq. 25)"
        p = sm.p
        sub = "w" if which == "w" else "b"
        forms = [formula(f"det M_{sub}(p)", sm.det, p, lhs_latex=rf"\det M_{sub}(p)")]
        deriv = v.analysis.derivations.get(which)
        if sm.limit is not None:
            forms.append(Formula(f"lim p→0 p G_{sub}(p)", sm.limit, lhs_latex=rf"\lim_{{p \to 0}} p\,G_{sub}(p)"))
        if deriv is not None and deriv.sigma is not None:
            name = "σ_S" if which == "w" else "σ_v"
            forms.append(Formula(name, deriv.sigma, lhs_latex=r"\sigma_S" if which == "w" else r"\sigma_v"))
            forms.append(Formula(f"γ_{sub}ᵀ", deriv.gamma, lhs_latex=rf"\gamma_{sub}^T"))
        out.append(_H(4, what))
        out.append(_Math(tuple(forms)))
        if sm.G is not None and v.scenario.network.n <= G_ENTRIES_LIMIT:
            entries = [Formula(label, expr, lhs_latex=label.replace("G_", "G_{").replace(" = ", "} = ") + "}")
                       for label, expr in _distinct_entries(sm.G, p)]
            out.append(_Math(tuple(entries), caption=f"The distinct entries of G_{sub}(p), factored over p and "
                                                     "its delay factors e^{-T p}."))
            forms += entries
        elif sm.G is None:
            out.append(_P(sm.G_note + "."))
        out.append(_P(sm.latex.get("limit_note", sm.limit_note)))
        tex.append(f"% {what}")
        tex.extend(rf"\[ {f.latex} \]" for f in forms)
        tex.append("")
    tex_text = "\n".join(tex) + "\n"
    out.append(_Latex("LaTeX of these formulas", tex_text, f"{FIGURE_DIR}/{slug}-formulas.tex"))
    return out, tex_text


def _scenario_blocks(v: Verification, slug: str, figures: dict[str, tuple[bytes, bytes]]) -> tuple[list, str]:
    a, chk, sc = v.analysis, v.analysis.check, v.scenario
    net = sc.network
    out: list = [_H(2, f"Scenario {v.name}", slug)]
    if sc.description:
        out.append(_P(sc.description))
    counts = _summary_line(v.checks)
    out.append(_P(f"{net.n} agents, {net.num_edges} links, dof {net.dof}, "
                  f"{'with' if v.leader else 'without'} a leader; models: "
                  + ", ".join(sorted({m.kind for m in sc.models})) +
                  f"; simulated {v.duration:g} s ({v.duration_reason}), {sc.simulation.mode}, step "
                  f"{sc.simulation.sample_period:g} s, history {sc.simulation.history}. Checks: {counts}."))
    if v.reconstructed:
        out.append(_H(3, "What was reconstructed"))
        out.append(_Pre("scenario file header", v.header))

    def fig(name):
        png, _ = figures[name]
        caption = FIGURES[name][1] if name in FIGURES else robustness.CAPTIONS[name]
        out.append(_Fig(f"{FIGURE_DIR}/{slug}-{name}.png", png, caption, f"{v.name}: {name}"))

    out.append(_H(3, "Network"))
    fig("network")

    out.append(_H(3, "Lemma 1"))
    rows = [(label, _yes(getattr(chk.lemma1_w, key)), _yes(getattr(chk.lemma1_b, key)))
            for key, label in _LEMMA1_ITEMS.items()]
    rows.append(("residual |L 1|, |gamma^T L| (tolerance)",
                 f"{chk.lemma1_w.residual_L1:.1e}, {chk.lemma1_w.residual_gammaL:.1e} ({chk.lemma1_w.tolerance:.1e})",
                 f"{chk.lemma1_b.residual_L1:.1e}, {chk.lemma1_b.residual_gammaL:.1e} ({chk.lemma1_b.tolerance:.1e})"))
    out.append(_Table(("item", "L_w", "L_b"), tuple(rows)))
    out.append(_P(chk.tree.explanation() + f" (items 1-2 by {chk.lemma1_w.eigenvalue_method})."))

    out.append(_H(3, "Predictions"))
    rate = a.decay_rate_predicted
    rows = [("gamma_w (left null vector of L_w)", _vec(chk.gamma_w), "Lemma 1"),
            ("gamma_b (left null vector of L_b)", _vec(chk.gamma_b), "Lemma 1"),
            ("sigma_S = 1 / (1 + sum gamma_w,i w_ij T_ij)", _num(chk.sigma_S, ".6g"), "Theorem 1's proof, gamma_w"),
            ("sigma_v = 1 / (1 + sum gamma_b,i b_ij T_ij)", _num(chk.sigma_v, ".6g"), "eq. (5), gamma_b")]
    if v.leader:
        rows.append(("consensus velocity q̇_L", _vec(chk.consensus_velocity), "Corollaries 1-2"))
    rows.append(("v̄ = sigma_v sum gamma_b,i q̇_i(0)", _vec(chk.vbar), "eq. (5), gamma_b (follower graph)"))
    rows.append(("decay rate r of the linear subsystems (error ∝ e^{-r t})", _num(rate),
                 "minus the rightmost non-zero root's real part"))
    out.append(_Table(("quantity", "value", "source / gamma used"), tuple(rows)))
    out.append(_P("Ambiguity: the paper's text defines v̄ of eq. (5) with the gamma of L_w, but the observer "
                  "(eq. 4) runs on B, and what it conserves is sum_i gamma_b,i v_i + sum_ij gamma_b,i b_ij "
                  "int_{t-T_ij}^t v_j; so eq. (5) is evaluated here with gamma_b (the left null vector of L_b). "
                  "The two agree when W and B are proportional (as in the paper's Section V, where every "
                  "link has w = 1, b = 1.5), and differ otherwise."))

    out.append(_H(3, "Symbolic model"))
    sym_blocks, tex = _symbolic_blocks(v, slug)
    out.extend(sym_blocks)

    out.append(_H(3, "Spectrum"))
    fig("spectrum")
    rows = []
    for which, r in a.roots.items():
        shown = [f"{z.real:.4f}{z.imag:+.4f}j" + (f" (x{int(mult)})" if mult > 1 else "")
                 for z, mult in zip(r.roots[:6], r.multiplicities[:6])]
        rows.append((which, r.method, ", ".join(shown),
                     f"{float(np.max(r.residuals)):.1e}", f"{r.spectral_abscissa:.6g}",
                     f"{a.rhp[which].count} (|p| <= {a.rhp[which].radius:.3g})",
                     "holds" if a.certificates[which].holds else "fails"))
    out.append(_Table(("subsystem", "method", "rightmost roots", "max residual", "spectral abscissa",
                       "roots in Re p >= 0 besides 0", "certificate"), tuple(rows)))

    out.append(_H(3, "Frequency domain"))
    fig("bode")
    fig("sweeps")
    if a.pade is not None:
        out.append(_P(f"Padé cross-check (W): orders {list(int(o) for o in a.pade.orders)}, root errors "
                      + ", ".join(f"{e:.1e}" for e in a.pade.errors) + f"; best order {a.pade.best_order}."))

    out.append(_H(3, "Time domain"))
    for name in ("positions_first", "velocities_first", "all_coordinates", "observer", "torques",
                 "disagreement", "convergence", "velocity_comparison", "remark3"):
        fig(name)

    out.append(_H(3, "Predicted against simulated"))
    target = "q̇_L" if v.leader else "v̄"
    cmps = [run.comparison for run in v.runs]

    def per_run(fn):
        return tuple(("diverged" if c is None else fn(c)) for c in cmps)

    rows = [(f"consensus velocity {target}", _vec(v.predicted_velocity),
             *per_run(lambda c: _vec(c.final_velocity.mean(axis=0))), "mean over agents of q̇_i(t_end)")]
    if v.predicted_velocity is not None:
        mismatched = any(c is not None and not np.array_equal(c.velocity_predicted, c.vbar_predicted) for c in cmps)
        rows.append(("max |q̇_i(t_end) - c| (c of the mismatch closed form)" if mismatched
                     else f"max |q̇_i(t_end) - {target}|", "0", *per_run(lambda c: _num(c.velocity_error, ".2e")), ""))
        rows.append((f"max |v_i(t_end) - {target}| (observer)", "0",
                     *per_run(lambda c: _num(c.observer_error, ".2e")), ""))
    if a.vbar_frequency is not None:
        rows.append((f"{target} by the final value theorem", _vec(a.vbar_frequency.reference),
                     _vec(a.vbar_frequency.vbar), "", "frequency path, extrapolated to ω = 0"
                     if a.vbar_frequency.extrapolation_method == "neville" else
                     "frequency path, the mean on a circle round p = 0"))
    if v.leader:
        rows.append(("max |q_i - q_L| at t_end", "0", *per_run(lambda c: _num(c.leader_tracking_error, ".2e")), ""))
    else:
        rows.append(("position spread at t_end", "0", *per_run(lambda c: f"{c.position_spread:.2e}"), ""))
    rows.append(("decay rate r (1/s), error ∝ e^{-r t}", *per_run(lambda c: _num(c.decay_rate_predicted))[:1],
                 *per_run(lambda c: _num(c.decay_rate_simulated)),
                 "predicted: slowest linear mode of the scenario's loop; simulated: log-linear fit of the tail"))
    header = ("quantity", "predicted", *(f"{run.label} run ({run.scenario.simulation.mode})" for run in v.runs),
              "note")
    out.append(_Table(header, tuple(tuple(r) + ("",) * (len(header) - len(r)) for r in rows)))

    if v.robustness is not None:
        rb = v.robustness
        out.append(_H(3, "Delay robustness"))
        out.append(_P("The paper's scheme against the classical delayed consensus laws on this graph (double "
                      "integrators, a_ij = w_ij, delays on both terms). The margin is a delay scale s*: with every "
                      "delay multiplied by s the closed loop keeps consensus for s in [0, s*). Delay independence "
                      "is claimed only with a proof (the Gershgorin certificates of the closed loop's blocks)."))
        out.append(_Table(("protocol", "delay-independent", "margin s*", "margin (s, equal delays)",
                           "crossing frequency (rad/s)", "stable scale intervals", "consensus at the file's delays"),
                          tuple(robustness.margin_rows(rb))))
        if "robustness-chart" in figures:
            fig("robustness-chart")
        if "robustness-crosscheck" in figures:
            fig("robustness-crosscheck")

    if v.real_links is not None:
        out += real_links.section_blocks(
            v.real_links, heading=_H, paragraph=_P, table=lambda h, rows, vc: _Table(h, rows, verdict_column=vc),
            figure=lambda name, cap: _Fig(f"{FIGURE_DIR}/{slug}-{name}.png", figures[name][0], cap, f"{v.name}: {name}"))

    out.append(_H(3, "Notes"))
    for note in v.notes:
        out.append(_P(note))
    return out, tex


def _all_blocks(verifications, generated: str, figures_by_slug):
    total = sum(len(v.checks) for v in verifications)
    all_checks = [c for v in verifications for c in v.checks]
    ok = all(v.passed for v in verifications)
    blocks: list = [_H(1, "delaycons verification report"), _P(generated),
                    _P("Wang & Cheng, \"Second-Order Consensus of Networked Mechanical Systems With Communication "
                       "Delays\": each claim checked by the graph formulas, the characteristic roots, the frequency "
                       "response with the exact delays, an exact symbolic derivation and a time-domain simulation."),
                    _P(f"Overall: {'ALL CHECKS PASS' if ok else 'NOT ALL CHECKS PASS'} — {_summary_line(all_checks)} "
                       f"({total} checks, {len(verifications)} scenario(s)). A check is PASS when the claim holds, "
                       "FAIL when the computation contradicts it, INCONCLUSIVE when this run cannot decide "
                       "(the table says what would).")]
    blocks += _checks_blocks(verifications)
    texts = []
    for v, (slug, figs) in zip(verifications, figures_by_slug):
        scenario_blocks, tex = _scenario_blocks(v, slug, figs)
        blocks += scenario_blocks
        texts.append((slug, tex))
    return blocks, texts


# ------------------------------------------------------------------ writers
def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _markdown(blocks) -> str:
    out = []
    for b in blocks:
        if isinstance(b, _H):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, _P):
            out.append(b.text)
        elif isinstance(b, _Table):
            out.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            for i, r in enumerate(b.rows):
                cells = [_md_cell(c) for c in r]
                if i in b.group_rows:
                    cells[0] = f"**{cells[0]}**"
                elif b.verdict_column is not None:
                    cells[b.verdict_column] = f"**{cells[b.verdict_column]}**"
                out.append("| " + " | ".join(cells) + " |")
        elif isinstance(b, _Fig):
            svg = b.file[:-4] + ".svg"
            out.append(f"![{b.alt}]({b.file})\n\n*{b.caption}* ([SVG]({svg}))")
        elif isinstance(b, _Math):
            for f in b.formulas:
                out.append(f"$$\n{f.latex}\n$$\n")
            if b.caption:
                out.append(f"*{b.caption}*")
        elif isinstance(b, _Latex):
            link = f" (also in [{Path(b.file).name}]({b.file}))" if b.file else ""
            out.append(f"<details><summary>{b.label}{link}</summary>\n\n```latex\n{b.text}```\n\n</details>")
        elif isinstance(b, _Pre):
            out.append(f"```text\n{b.text}\n```")
        out.append("")
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 1200px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.82em; }
th, td { border: 1px solid #bbb; padding: 3px 6px; vertical-align: top; text-align: left; }
th { background: #eef2f7; }
td.PASS { background: #d9f2d9; color: #135213; font-weight: bold; }
td.FAIL { background: #f8d0d0; color: #8a1010; font-weight: bold; }
td.INCONCLUSIVE { background: #fdf0c8; color: #6b4e00; font-weight: bold; }
tr.group td { background: #e4e9f0; font-weight: bold; }
figure { margin: 1.2em 0; }
figure img { width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
math[display="block"] { margin: 0.5em 0; font-size: 1.05em; }
.formulas { margin: 0.6em 0 1em 1em; }
pre { background: #f6f6f6; padding: 0.6em; white-space: pre-wrap; word-break: break-all; font-size: 0.78em; }
details { margin: 0.5em 0; font-size: 0.85em; }
.label { font-size: 0.8em; color: #555; margin-bottom: -0.6em; }
"""

# The page's own checks, recorded as attributes of <body> after the load event, so a headless
# browser's --dump-dom shows them: how many <img> decoded to a non-zero size, how many <math>
# elements were laid out with a non-zero height, and whether raw LaTeX shows in the rendered text
# (innerText leaves out the collapsed <details> that hold it on purpose).
_ONLOAD = """
window.addEventListener("load", function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } }
  var maths = document.getElementsByTagName("math"), laid = 0;
  for (var j = 0; j < maths.length; j++) { if (maths[j].getBoundingClientRect().height > 0) { laid++; } }
  var text = document.body.innerText;
  document.body.setAttribute("data-images-total", String(imgs.length));
  document.body.setAttribute("data-images-decoded", String(ok));
  document.body.setAttribute("data-math-total", String(maths.length));
  document.body.setAttribute("data-math-rendered", String(laid));
  document.body.setAttribute("data-raw-latex-visible",
                             String(text.indexOf("\\\\frac") >= 0 || text.indexOf("\\\\left") >= 0));
});
"""


def _html(blocks) -> str:
    e = html.escape
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           "<title>delaycons verification report</title>", f"<style>{_CSS}</style>",
           f"<script>{_ONLOAD}</script>", "</head>", "<body>"]
    for b in blocks:
        if isinstance(b, _H):
            anchor = f' id="{e(b.anchor)}"' if b.anchor else ""
            out.append(f"<h{b.level}{anchor}>{e(b.text)}</h{b.level}>")
        elif isinstance(b, _P):
            out.append(f"<p>{e(b.text)}</p>")
        elif isinstance(b, _Table):
            cls = f' class="{b.cls}"' if b.cls else ""
            out.append(f"<table{cls}><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in b.header)
                       + "</tr></thead><tbody>")
            for i, r in enumerate(b.rows):
                if i in b.group_rows:
                    out.append(f'<tr class="group"><td colspan="{len(b.header)}">{e(str(r[0]))}</td></tr>')
                    continue
                cells = []
                for j, c in enumerate(r):
                    klass = f' class="{e(c)}"' if j == b.verdict_column else ""
                    cells.append(f"<td{klass}>{e(str(c))}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, _Fig):
            data = base64.b64encode(b.png).decode("ascii")
            svg = b.file[:-4] + ".svg"
            out.append(f'<figure><img src="data:image/png;base64,{data}" alt="{e(b.alt)}">'
                       f'<figcaption>{e(b.caption)} (<a href="{e(svg)}">SVG</a>)</figcaption></figure>')
        elif isinstance(b, _Math):
            out.append('<div class="formulas">' + "".join(f.mathml for f in b.formulas) + "</div>")
            if b.caption:
                out.append(f'<p class="label">{e(b.caption)}</p>')
        elif isinstance(b, _Latex):
            link = f' (also in <a href="{e(b.file)}">{e(Path(b.file).name)}</a>)' if b.file else ""
            out.append(f"<details><summary>{e(b.label)}{link}</summary><pre>{e(b.text)}</pre></details>")
        elif isinstance(b, _Pre):
            out.append(f'<div class="label">{e(b.label)}</div><pre>{e(b.text)}</pre>')
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


def _json_float(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _checks_json(verifications, generated: str) -> str:
    scen = []
    for v in verifications:
        a = v.analysis
        runs = []
        for run in v.runs:
            c, r = run.comparison, run.result
            runs.append({
                "run": run.label, "mode": run.scenario.simulation.mode, "duration": v.duration,
                "diverged": run.diverged or None,
                "final_velocity": None if c is None else c.final_velocity.tolist(),
                "observer_final": None if r is None else r.v[-1].tolist(),
                "velocity_error": None if c is None else _json_float(c.velocity_error),
                "position_spread": None if c is None else _json_float(c.position_spread),
                "leader_tracking_error": None if c is None else _json_float(c.leader_tracking_error),
                "decay_rate_simulated": None if c is None else _json_float(c.decay_rate_simulated),
                "decay_rate_predicted": None if c is None else _json_float(c.decay_rate_predicted),
                "decision_levels": {k: _json_float(cv.level) for k, cv in run.convergence.items()},
            })
        scen.append({
            "name": v.name,
            "passed": v.passed,
            "counts": v.counts,
            "leader": v.leader,
            "duration": v.duration,
            "duration_reason": v.duration_reason,
            "predictions": {
                "sigma_S": _json_float(a.check.sigma_S), "sigma_v": _json_float(a.check.sigma_v),
                "gamma_w": None if a.check.gamma_w is None else [float(x) for x in a.check.gamma_w],
                "gamma_b": None if a.check.gamma_b is None else [float(x) for x in a.check.gamma_b],
                "consensus_velocity": None if v.predicted_velocity is None else [float(x) for x in v.predicted_velocity],
                "vbar_gamma": "gamma_b (left null vector of L_b); the paper's text names gamma of L_w",
                "decay_rate": _json_float(a.decay_rate_predicted),
                "decay_rate_convention": "positive rates: an error decaying like e^{-r t} has rate r (1/s)",
            },
            "runs": runs,
            "checks": [c.as_dict() for c in v.checks],
            **({} if v.real_links is None else {"real_links": v.real_links.as_json()}),
        })
    all_checks = [c for v in verifications for c in v.checks]
    counts = {x.value: sum(c.verdict is x for c in all_checks) for x in Verdict}
    doc = {"generated": generated, "passed": all(v.passed for v in verifications), "counts": counts,
           "scenarios": scen}
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def checks_table_text(verifications) -> str:
    """The checks table as plain text (what the command prints)."""
    rows = [("scenario", "statement", "claim", "measured", "required", "verdict")]
    for v in verifications:
        for c in v.checks:
            rows.append((v.name, c.statement, c.claim, c.detail, c.requirement,
                         c.verdict.value + (f" ({c.decide})" if c.decide else "")))
    widths = [min(max(len(r[i]) for r in rows), cap) for i, cap in enumerate((22, 12, 44, 56, 14, 40))]

    def cut(text, w):
        return text if len(text) <= w else text[:w - 1] + "…"
    lines = ["  ".join(cut(c, w).ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n"


def render_report(verifications, directory, *, generated: str) -> list[Path]:
    """Write report.md, report.html, checks.json and figures/*.png|svg|tex into ``directory``.

    Parameters
    ----------
    verifications : sequence of Verification
    directory : path
        An existing, empty directory (the caller swaps it into place).
    generated : str
        The one line that may differ between runs (date, version).

    Returns
    -------
    list of Path: the files written.
    """
    directory = Path(directory)
    (directory / FIGURE_DIR).mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    taken: set[str] = set()
    figures_by_slug = []
    for v in verifications:
        slug = _slug(v.name, taken)
        figs = {}
        drawn = dict(draw_figures(v))
        if v.real_links is not None:
            drawn.update(real_links.draw_figures(v.real_links))
        if v.robustness is not None:
            drawn.update(robustness.draw_figures(v.robustness))
        for name, fig in drawn.items():
            png, svg = encode(fig)
            for ext, data in (("png", png), ("svg", svg)):
                path = directory / FIGURE_DIR / f"{slug}-{name}.{ext}"
                path.write_bytes(data)
                written.append(path)
            figs[name] = (png, svg)
        figures_by_slug.append((slug, figs))
    blocks, texts = _all_blocks(verifications, generated, figures_by_slug)
    for slug, tex in texts:
        if tex:
            path = directory / FIGURE_DIR / f"{slug}-formulas.tex"
            path.write_text(tex, encoding="utf-8")
            written.append(path)
    for name, text in ((REPORT_MD, _markdown(blocks)), (REPORT_HTML, _html(blocks)),
                       (CHECKS_JSON, _checks_json(verifications, generated))):
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
