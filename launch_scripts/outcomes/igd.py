"""The IGD kind's outcomes (Ch. 7): intruders detected or missed, the game mode of the epochs,
T-steps per full scan, and the exact detection probability over the appearance time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from launch_scripts.outcomes import Outcomes, igd_exact
from launch_scripts.outcomes.metric import Metric, num, when
from launch_scripts.outcomes.plot import MARKERS, Series, axis_words, err_bars, ntxt, tex

COLUMNS = ("appeared", "detected", "missed", "epochs_per_full_scan", "coop_share", "noncoop_share",
           "absent_share", "appear_time", "epochs_ended", "co_locations")


def _appeared_detected(intruders: list[dict[str, Any]]) -> tuple[int, int]:
    """An intruder "appeared" or not; a run's appeared intruders are detected, or missed (a crosser
    that escaped, a hider not found in time). Returns (appeared, detected)."""
    appeared = [x for x in intruders if x["appeared"] is not None]
    return len(appeared), sum(1 for x in appeared if x["status"] == "detected")


def row(s: dict[str, Any]) -> dict[str, Any]:
    g = s["igd"]
    appeared, det = _appeared_detected(g["intruders"])
    modes: dict[str, int] = {}
    for a in (s.get("agents") or {}).values():
        for k, v in (a or {}).get("modes", {}).items():
            modes[k] = modes.get(k, 0) + v
    tot = sum(modes.values()) or 1
    return {"appeared": appeared, "detected": det, "missed": appeared - det,
            "epochs_per_full_scan": g.get("mean_epochs_per_period") or "",
            "coop_share": round(modes.get("coop", 0) / tot, 6),
            "noncoop_share": round(modes.get("noncoop", 0) / tot, 6),
            "absent_share": round(modes.get("absent", 0) / tot, 6),
            "appear_time": ";".join(f"{x['appear']:.6f}" for x in g["intruders"]),
            "epochs_ended": g.get("epochs_ended", ""), "co_locations": g.get("co_locations", "")}


def _co_share(r: dict[str, Any]) -> float | None:
    ended = num(r["epochs_ended"])
    return None if not ended else (num(r["co_locations"]) or 0.0) / ended


METRICS = (
    Metric("detection_rate", "detection rate", "rate",
           when(lambda r: (num(r["appeared"]) or 0) > 0, lambda r: (num(r["missed"]) or 0) == 0), +1, headline=True),
    Metric("epochs_per_full_scan", "T-steps per full scan", "mean", lambda r: num(r["epochs_per_full_scan"]), -1),
    Metric("coop_share", "coop epochs", "mean", lambda r: num(r["coop_share"])),
    Metric("noncoop_share", "non-coop epochs", "mean", lambda r: num(r["noncoop_share"])),
    Metric("absent_share", "absent epochs", "mean", lambda r: num(r["absent_share"])),
    Metric("co_location_share", "epochs ending with two robots on one cell", "mean", _co_share, -1),
)


def brief(s: dict[str, Any]) -> str:
    appeared, det = _appeared_detected((s.get("igd") or {}).get("intruders") or [])
    return f"{appeared} intruders appeared, {det} detected"


def exact(cfg: dict[str, Any], cfg_dir: Any) -> dict[str, Any]:
    """The exact detection probability over the appearance time (launch_scripts/outcomes/igd_exact.py)."""
    try:
        return igd_exact.exact_detection(cfg, cfg_dir)
    except igd_exact.NotExact as e:
        return {"exact": False, "why": str(e)}


MODES = (("coop_share", "coop"), ("noncoop_share", "non-coop"), ("absent_share", "absent"))


def modes_figure(sd: Path, sr: Series, plt: Any, tag: str) -> list[Path]:
    """The share of epochs in each game mode, for the series that play IGD."""
    playing = {lb: g for lb, g in sr.groups.items() if any((r["coop_share"] or 0) + (r["noncoop_share"] or 0) > 0
                                                         for r in g if r["coop_share"] == r["coop_share"])}
    if not playing:
        return []
    fig, axs = plt.subplots(1, len(playing), figsize=(max(5.4, 4.4 * len(playing)), 4.4), squeeze=False, sharey=True,
                            layout="constrained")
    offs = sr.offsets(len(MODES))
    for ax, (label, g) in zip(axs[0], playing.items()):
        for i, (col, name) in enumerate(MODES):
            xs = [sr.pos(r["_x"]) + offs[i] for r in g]
            ax.errorbar(xs, [r[col] for r in g], yerr=err_bars(g, col), marker=MARKERS[i], color=f"C{i}", capsize=3,
                        markersize=5, label=name)
        sr.finish(ax, "share of epochs")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(tex(f"{label} ({ntxt(g, 'coop_share')} runs)"), fontsize=8)
    for ax in axs[0][1:]:
        ax.set_ylabel("")
    fig.suptitle(tex(f"game mode of the epochs against {axis_words(sr.x).split(' (')[0]}") + f"\nsweep {tag}",
                 fontsize=10)
    handles, labels = axs[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8, frameon=False,
               title="mean share of a run's epochs; bars: 95 % Student t interval", title_fontsize=8)
    fig.savefig(sd / "modes.png", dpi=110)
    plt.close(fig)
    return [sd / "modes.png"]


OUTCOMES = Outcomes(
    COLUMNS, row, METRICS,
    shown=("detection_rate", "epochs_per_full_scan", "coop_share", "noncoop_share", "absent_share",
           "co_location_share"),
    figures=(("detection_rate", "detection_rate.png", "detection rate (fraction of runs)", "detection rate"),),
    brief=brief, extra_figures=modes_figure, exact=exact, exact_drive="igd.appear",
    exact_words=("the appearance time",
                 "Where the seed drives only the intruder's appearance time (no fault draws, fixed deployment), "
                 "the robots follow one fixed path and the outcome is a function of that time alone. Its "
                 "expectation is computed exactly, over every tick the intruder can appear at, weighted by the "
                 "uniform distribution of the time (launch_scripts/outcomes/igd_exact.py)", "appearance ticks"),
    aliases={"escaped": lambda r: (num(r.get("missed")) or 0) > 0})
