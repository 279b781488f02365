"""The figures of the stereo evaluations as text tables (what ``stereo eval-*`` prints).

``disparity_table``, ``depth_table`` and ``localization_table`` take the dicts of
``evaluate.disparity_metrics``, ``evaluate.mean_depth_metrics`` (with ``depth_eval``'s keys) and
``evaluate.localization_metrics``.
"""

from __future__ import annotations


def fmt(value, percent: bool = False) -> str:
    if value is None:
        return "-"
    return f"{100 * value:.2f}%" if percent else f"{value:.3f}"


def disparity_table(figures: dict) -> str:
    keys = ("epe", "rmse", "bad1", "bad2", "bad3", "bad4", "d1")
    lines = [f"{'':10s}" + "".join(f"{k:>9s}" for k in keys)]
    for section in ("all", "estimated"):
        row = figures[section]
        lines.append(f"{section:10s}" + "".join(f"{fmt(row[k], k not in ('epe', 'rmse')):>9s}" for k in keys))
    lines.append(f"density {fmt(figures['density'], True)} of {figures['pixels']} ground-truth pixels")
    depth = figures.get("depth")
    if depth:
        lines.append("depth: " + ", ".join(f"{k} {fmt(v)}" for k, v in depth.items() if k != "pixels")
                     + f" over {depth['pixels']} pixels")
    return "\n".join(lines)


def depth_table(figures: dict) -> str:
    keys = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "log10", "delta1", "delta2", "delta3")
    lines = ["".join(f"{k:>10s}" for k in keys),
             "".join(f"{fmt(figures[k]):>10s}" for k in keys),
             f"{figures['images']} map{'s' if figures['images'] != 1 else ''}, {figures['pixels']} pixels with a "
             f"true depth in {figures['min_depth_m']:g}..{figures['max_depth_m']:g} m and a prediction "
             f"(coverage {fmt(figures['coverage'], True)}); figures are means over the maps"]
    missing = figures.get("missing_predictions")
    if missing:
        lines.append(f"{len(missing)} of the {figures['images']} ground-truth maps have no prediction "
                     f"({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}): counted as maps without a "
                     "predicted pixel (coverage 0)")
    return "\n".join(lines)


def localization_table(figures: dict) -> str:
    lines = [f"matched {figures['matched']} of {figures['objects']} objects, missed {figures['missed']} "
             f"({figures['without_depth']} matched without depth), {figures['false_positives']} false positives",
             f"depth error: median {fmt(figures['median_abs_depth_error_m'])} m, mean "
             f"{fmt(figures['mean_abs_depth_error_m'])} m, median relative "
             f"{fmt(figures['median_rel_depth_error'], True)}",
             f"3D RMSE: location_3d {fmt(figures['rmse_location_3d_m'])} m, base_3d "
             f"{fmt(figures['rmse_base_3d_m'])} m; diameter error: median "
             f"{fmt(figures['median_abs_diameter_error_m'])} m ({fmt(figures['median_rel_diameter_error'], True)})",
             f"{'distance':>10s}{'objects':>9s}{'matched':>9s}{'median m':>10s}{'mean m':>9s}{'median %':>10s}"]
    for name, row in figures["by_distance"].items():
        lines.append(f"{name + ' m':>10s}{row['objects']:>9d}{row['matched']:>9d}"
                     f"{fmt(row['median_abs_depth_error_m']):>10s}{fmt(row['mean_abs_depth_error_m']):>9s}"
                     f"{fmt(row['median_rel_depth_error'], True):>10s}")
    rows = [(f"source {name}", row) for name, row in figures["by_source"].items() if row["objects"]]
    rows += [(name, row) for name, row in figures["by_estimate"].items() if row["matched"]]
    if rows and [name for name, _ in rows] != ["source stereo"]:
        lines.append(f"{'depth of':>16s}{'objects':>9s}{'median m':>10s}{'median %':>10s}   median % by distance "
                     + " ".join(figures["by_distance"]))
        for name, row in rows:
            bins = " ".join(fmt(b["median_rel_depth_error"], True) for b in row["by_distance"].values())
            lines.append(f"{name:>16s}{row['matched']:>9d}{fmt(row['median_abs_depth_error_m']):>10s}"
                         f"{fmt(row['median_rel_depth_error'], True):>10s}   {bins}")
    fallback = figures["fallback"]
    if fallback["stereo_failed"]:
        lines.append(f"stereo failed on {fallback['stereo_failed']} matched objects: {fallback['recovered']} got a depth "
                     f"from another source (median error {fmt(fallback['median_rel_depth_error'], True)})")
    return "\n".join(lines)
