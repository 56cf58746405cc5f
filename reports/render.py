"""Render verifications into a report directory: report.md, report.html, checks.json, figures.

The page is built once as a list of blocks (headings, paragraphs, tables, figures, LaTeX) and
written twice, as Markdown (figures linked as files) and as a self-contained HTML page (figures
embedded as base64 PNG, LaTeX in ``<pre>``; no network access needed to open it). Apart from the
``generated`` line, the same verifications give byte-identical files.
"""
from __future__ import annotations

import base64
import html
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .figures import FIGURES, draw_figures, encode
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


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _check_rows(checks, with_scenario: str | None = None):
    rows = []
    for c in checks:
        row = (c.group, c.claim, c.path, c.method, c.measured, c.tolerance, _verdict(c.passed))
        rows.append(((with_scenario,) + row) if with_scenario is not None else row)
    return rows


_CHECK_HEADER = ("claim of the paper", "statement", "path", "method", "measured", "tolerance", "result")


def _scenario_blocks(v: Verification, slug: str, figures: dict[str, tuple[bytes, bytes]]) -> list:
    a, chk, sc = v.analysis, v.analysis.check, v.scenario
    net = sc.network
    out: list = [_H(2, f"Scenario {v.name}", slug)]
    if sc.description:
        out.append(_P(sc.description))
    passed = sum(c.passed for c in v.checks)
    out.append(_P(f"{net.n} agents, {net.num_edges} links, dof {net.dof}, "
                  f"{'with' if v.leader else 'without'} a leader; models: "
                  + ", ".join(sorted({m.kind for m in sc.models})) +
                  f"; simulated {sc.simulation.duration:g} s, {sc.simulation.mode}, step "
                  f"{sc.simulation.sample_period:g} s, history {sc.simulation.history}. "
                  f"Checks: {passed} of {len(v.checks)} pass."))
    out.append(_H(3, "What was reconstructed"))
    if v.header:
        out.append(_Pre("scenario file header", v.header))
    else:
        out.append(_P("The scenario file states nothing as reconstructed (no header comment)."))

    def fig(name):
        png, _ = figures[name]
        out.append(_Fig(f"{FIGURE_DIR}/{slug}-{name}.png", png, FIGURES[name][1], f"{v.name}: {name}"))

    out.append(_H(3, "Network"))
    fig("network")

    out.append(_H(3, "Lemma 1"))
    rows = [(label, _verdict(getattr(chk.lemma1_w, key)), _verdict(getattr(chk.lemma1_b, key)))
            for key, label in _LEMMA1_ITEMS.items()]
    rows.append(("residual |L 1|, |gamma^T L| (tolerance)",
                 f"{chk.lemma1_w.residual_L1:.1e}, {chk.lemma1_w.residual_gammaL:.1e} ({chk.lemma1_w.tolerance:.1e})",
                 f"{chk.lemma1_b.residual_L1:.1e}, {chk.lemma1_b.residual_gammaL:.1e} ({chk.lemma1_b.tolerance:.1e})"))
    out.append(_Table(("item", "L_w", "L_b"), tuple(rows)))
    out.append(_P(chk.tree.explanation() + f" (eigenvalues by {chk.lemma1_w.eigenvalue_method})."))

    out.append(_H(3, "Predictions"))
    rows = [("gamma_w (left null vector of L_w)", _vec(chk.gamma_w), "Lemma 1"),
            ("gamma_b (left null vector of L_b)", _vec(chk.gamma_b), "Lemma 1"),
            ("sigma_S = 1 / (1 + sum gamma_w,i w_ij T_ij)", _num(chk.sigma_S, ".6g"), "Theorem 1's proof, gamma_w"),
            ("sigma_v = 1 / (1 + sum gamma_b,i b_ij T_ij)", _num(chk.sigma_v, ".6g"), "eq. (5), gamma_b")]
    if v.leader:
        rows.append(("consensus velocity q̇_L", _vec(chk.predicted_velocity), "Corollaries 1-2"))
    else:
        rows.append(("v̄ = sigma_v sum gamma_b,i q̇_i(0)", _vec(chk.vbar), "eq. (5), gamma_b"))
    rows.append(("decay rate (spectral abscissa)", _num(a.decay_rate_predicted), "rightmost non-zero root"))
    out.append(_Table(("quantity", "value", "source / gamma used"), tuple(rows)))
    out.append(_P("Ambiguity: the paper's text defines v̄ of eq. (5) with the gamma of L_w, but the observer "
                  "(eq. 4) runs on B, and what it conserves is sum_i gamma_b,i v_i + sum_ij gamma_b,i b_ij "
                  "int_{t-T_ij}^t v_j; so eq. (5) is evaluated here with gamma_b (the left null vector of L_b). "
                  "The two agree when W and B are proportional (as in the paper's Section V, where every "
                  "link has w = 1, b = 1.5), and differ otherwise."))

    out.append(_H(3, "Symbolic model (LaTeX)"))
    if v.symbolic:
        for which, sm in v.symbolic.items():
            what = "G(p) = M(p)^{-1}, eq. (15)" if which == "w" else "the observer's G_b(p), eq. (4)"
            if v.leader:
                what += ", grounded by the leader (eq. 25)"
            out.append(_P(f"{what}: {sm.G_note}."))
            if "G" in sm.latex:
                out.append(_Pre(f"G_{which}(p)", "G(p) = " + sm.latex["G"]))
            else:
                out.append(_Pre(f"M_{which}(p)", "M(p) = " + sm.latex["M"]))
            out.append(_Pre(f"det M_{which}(p)", r"\det M(p) = " + sm.latex["det"]))
            out.append(_Pre(f"lim p G_{which}(p)", r"\lim_{p \to 0} p\,G(p) = " + sm.latex["limit"]))
            out.append(_P(sm.latex.get("limit_note", sm.limit_note)))
    else:
        out.append(_P("Not formed: the network has too many agents for the symbolic model."))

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

    out.append(_H(3, "Frequency sweeps"))
    fig("sweeps")
    if a.pade is not None:
        out.append(_P(f"Padé cross-check (W): orders {list(int(o) for o in a.pade.orders)}, root errors "
                      + ", ".join(f"{e:.1e}" for e in a.pade.errors) + f"; best order {a.pade.best_order}."))

    out.append(_H(3, "Time domain"))
    for name in ("positions_first", "velocities_first", "all_coordinates", "observer", "decay", "remark3"):
        fig(name)

    out.append(_H(3, "Predicted against simulated"))
    s, r3 = v.simulation, v.remark3
    sc_cmp, r3_cmp = v.simulation_comparison, v.remark3_comparison
    target = "q̇_L" if v.leader else "v̄"
    rows = [(f"consensus velocity {target}", _vec(v.predicted_velocity),
             _vec(s.final_velocity.mean(axis=0)), _vec(r3.final_velocity.mean(axis=0)),
             "mean over agents of q̇_i(t_end)")]
    if v.predicted_velocity is not None:
        rows.append((f"max |q̇_i(t_end) - {target}|", "0",
                     f"{np.abs(s.final_velocity - v.predicted_velocity).max():.2e}",
                     f"{np.abs(r3.final_velocity - v.predicted_velocity).max():.2e}", ""))
        rows.append((f"max |v_i(t_end) - {target}| (observer)", "0",
                     f"{np.abs(s.v[-1] - v.predicted_velocity).max():.2e}",
                     f"{np.abs(r3.v[-1] - v.predicted_velocity).max():.2e}", ""))
    if a.vbar_frequency is not None:
        rows.append((f"{target} by the final value theorem", _vec(a.vbar_frequency.reference),
                     _vec(a.vbar_frequency.vbar), "", "frequency path, extrapolated to ω = 0"))
    if v.leader:
        rows.append(("max |q_i - q_L| at t_end", "0", _num(sc_cmp.leader_tracking_error, ".2e"),
                     _num(r3_cmp.leader_tracking_error, ".2e"), ""))
    else:
        rows.append(("position spread at t_end", "0", f"{sc_cmp.position_spread:.2e}",
                     f"{r3_cmp.position_spread:.2e}", ""))
    rows.append(("decay rate (1/s), scenario run", _num(sc_cmp.decay_rate_predicted), _num(sc_cmp.decay_rate_simulated),
                 "", "slowest linear mode vs log-linear fit of the tail above the run's floor"))
    rows.append(("decay rate (1/s), Remark 3 run", _num(r3_cmp.decay_rate_predicted), "",
                 _num(r3_cmp.decay_rate_simulated), "the same, with the sliding loop s' = -k s"))
    out.append(_Table(("quantity", "predicted", f"simulated ({s.settings.mode})",
                       f"Remark 3 ({r3.settings.mode})", "note"), tuple(rows)))
    out.append(_P("The predicted decay rate is the slowest linear mode of the simulated loop: the spectral abscissa "
                  "of the linear subsystems and, for Remark 3's controller, the sliding loop s' = -k s. With the "
                  "adaptive controller (arms) the tail of q̇_i - v̄ is governed by the adaptation transient of the "
                  "parameter estimates, which is not predicted, so the fitted rate of the scenario's run can differ "
                  "from it; the Remark 3 run (double integrators, a linear loop) is the fair comparison."))

    out.append(_H(3, "Checks"))
    out.append(_Table(_CHECK_HEADER, tuple(_check_rows(v.checks)), verdict_column=6, cls="checks"))
    out.append(_H(3, "Notes"))
    for note in v.notes:
        out.append(_P(note))
    return out


def _all_blocks(verifications, generated: str, figures_by_slug):
    ok = all(v.passed for v in verifications)
    total = sum(len(v.checks) for v in verifications)
    failed = sum(not c.passed for v in verifications for c in v.checks)
    blocks: list = [_H(1, "delaycons verification report"), _P(generated),
                    _P("Wang & Cheng, \"Second-Order Consensus of Networked Mechanical Systems With Communication "
                       "Delays\": each claim checked by the graph formulas, the characteristic roots, the frequency "
                       "response with the exact delays, an exact symbolic derivation and a time-domain simulation."),
                    _P(f"Overall: {'ALL CHECKS PASS' if ok else f'{failed} CHECK(S) FAIL'} ({total} checks, "
                       f"{len(verifications)} scenario(s))."),
                    _H(2, "Checks, all scenarios", "checks")]
    rows = []
    for v in verifications:
        rows += _check_rows(v.checks, with_scenario=v.name)
    blocks.append(_Table(("scenario",) + _CHECK_HEADER, tuple(rows), verdict_column=7, cls="checks"))
    for v, (slug, figs) in zip(verifications, figures_by_slug):
        blocks += _scenario_blocks(v, slug, figs)
    return blocks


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
            for r in b.rows:
                cells = [_md_cell(c) for c in r]
                if b.verdict_column is not None:
                    cells[b.verdict_column] = f"**{cells[b.verdict_column]}**"
                out.append("| " + " | ".join(cells) + " |")
        elif isinstance(b, _Fig):
            svg = b.file[:-4] + ".svg"
            out.append(f"![{b.alt}]({b.file})\n\n*{b.caption}* ([SVG]({svg}))")
        elif isinstance(b, _Pre):
            out.append(f"{b.label}:\n\n```latex\n{b.text}\n```" if b.label.startswith(("G", "M", "det", "lim"))
                       else f"```text\n{b.text}\n```")
        out.append("")
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.82em; }
th, td { border: 1px solid #bbb; padding: 3px 6px; vertical-align: top; text-align: left; }
th { background: #eef2f7; }
td.PASS { background: #d9f2d9; color: #135213; font-weight: bold; }
td.FAIL { background: #f8d0d0; color: #8a1010; font-weight: bold; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
pre { background: #f6f6f6; padding: 0.6em; white-space: pre-wrap; word-break: break-all; font-size: 0.78em; }
.label { font-size: 0.8em; color: #555; margin-bottom: -0.6em; }
"""

# The page's own check that its figures decoded: after the load event it records how many <img>
# elements have a non-zero naturalWidth (a headless browser's --dump-dom then shows it).
_ONLOAD = """
window.addEventListener("load", function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } }
  document.body.setAttribute("data-images-total", String(imgs.length));
  document.body.setAttribute("data-images-decoded", String(ok));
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
            for r in b.rows:
                cells = []
                for i, c in enumerate(r):
                    klass = f' class="{e(c)}"' if i == b.verdict_column else ""
                    cells.append(f"<td{klass}>{e(str(c))}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, _Fig):
            data = base64.b64encode(b.png).decode("ascii")
            out.append(f'<figure><img src="data:image/png;base64,{data}" alt="{e(b.alt)}">'
                       f"<figcaption>{e(b.caption)}</figcaption></figure>")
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
        a, s, cmp3 = v.analysis, v.simulation_comparison, v.remark3_comparison
        scen.append({
            "name": v.name,
            "passed": v.passed,
            "leader": v.leader,
            "predictions": {
                "sigma_S": _json_float(a.check.sigma_S), "sigma_v": _json_float(a.check.sigma_v),
                "gamma_w": None if a.check.gamma_w is None else [float(x) for x in a.check.gamma_w],
                "gamma_b": None if a.check.gamma_b is None else [float(x) for x in a.check.gamma_b],
                "consensus_velocity": None if v.predicted_velocity is None else [float(x) for x in v.predicted_velocity],
                "vbar_gamma": "gamma_b (left null vector of L_b); the paper's text names gamma of L_w",
                "decay_rate": _json_float(a.decay_rate_predicted),
            },
            "simulated": {
                "final_velocity": s.final_velocity.tolist(),
                "observer_final": v.simulation.v[-1].tolist(),
                "velocity_error": _json_float(s.velocity_error),
                "position_spread": _json_float(s.position_spread),
                "leader_tracking_error": _json_float(s.leader_tracking_error),
                "decay_rate": _json_float(s.decay_rate_simulated),
                "remark3_velocity_error": _json_float(cmp3.velocity_error),
                "remark3_decay_rate": _json_float(cmp3.decay_rate_simulated),
                "remark3_decay_rate_predicted": _json_float(cmp3.decay_rate_predicted),
            },
            "checks": [c.as_dict() for c in v.checks],
        })
    doc = {"generated": generated, "passed": all(v.passed for v in verifications), "scenarios": scen}
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def checks_table_text(verifications) -> str:
    """The checks table as plain text (what the command prints)."""
    rows = [("scenario", "claim", "statement", "measured", "tolerance", "result")]
    for v in verifications:
        for c in v.checks:
            rows.append((v.name, c.group, c.claim, c.measured, c.tolerance, _verdict(c.passed)))
    widths = [min(max(len(r[i]) for r in rows), cap) for i, cap in enumerate((22, 12, 48, 60, 24, 6))]

    def cut(text, w):
        return text if len(text) <= w else text[:w - 1] + "…"
    lines = ["  ".join(cut(c, w).ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines) + "\n"


def render_report(verifications, directory, *, generated: str) -> list[Path]:
    """Write report.md, report.html, checks.json and figures/*.png|svg into ``directory``.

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
        for name, fig in draw_figures(v).items():
            png, svg = encode(fig)
            for ext, data in (("png", png), ("svg", svg)):
                path = directory / FIGURE_DIR / f"{slug}-{name}.{ext}"
                path.write_bytes(data)
                written.append(path)
            figs[name] = (png, svg)
        figures_by_slug.append((slug, figs))
    blocks = _all_blocks(verifications, generated, figures_by_slug)
    for name, text in ((REPORT_MD, _markdown(blocks)), (REPORT_HTML, _html(blocks)),
                       (CHECKS_JSON, _checks_json(verifications, generated))):
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
