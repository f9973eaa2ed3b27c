"""``fondue log inspect`` for people: a :class:`~fondue_cli.logs.info.LogInfo` as text."""

from __future__ import annotations

import time

from fondue_cli.logs import channels as ch
from fondue_cli.logs.info import LogInfo


def _mm(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.4f}"


def _rad(x: float | None) -> str:
    return "-" if x is None else f"{x:.2e}"


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)


def _label(key: str) -> int:
    return int(key) if key.isdigit() else 1 << 30


def format_info(info: LogInfo) -> str:
    lines = []
    state = "TRUNCATED" if info.truncated else "DAMAGED" if info.damaged else "complete"
    lines.append(f"{info.path}: {state} MCAP log ({_size(info.size_bytes)}, profile '{info.profile or '-'}', "
                 f"{info.messages} messages" + (f" in {info.chunks} chunks" if info.chunks is not None else "") + ")")
    if info.damaged:
        from fondue_cli.logs.recover import describe_damage

        lines.append(f"  damaged: {describe_damage(info.damaged)}")
        for d in info.damaged[:20]:
            when = (f", t = {d['t_start_s']:.3f} .. {d['t_end_s']:.3f} s" if "t_start_s" in d else "")
            count = f", {d['messages']} messages" if d.get("messages") is not None else ""
            lines.append(f"    {d['what']} at byte {d['offset']} ({_size(d['length'])}{when}{count}): {d['why']}")
        if len(info.damaged) > 20:
            lines.append(f"    ... and {len(info.damaged) - 20} more")
        if not info.truncated:
            lines.append(f"  every other chunk is readable; keep it with: fondue log repair {info.path} "
                         "-o FIXED.mcap")
    elif info.complete and info.verified:
        lines.append("  integrity: every byte of the data and the summary matches its CRC")
    if info.truncated:
        lines.append(f"  truncated: {info.problem}")
        r = info.recovered or {}
        lines.append(f"  recovered: {r.get('messages', 0)} messages, {info.duration_s:.3f} s of data "
                     f"({_size(r.get('bytes_read', 0))} of {_size(info.size_bytes)} readable); "
                     f"make it valid with: fondue log repair {info.path} -o FIXED.mcap")
    run = info.metadata.get(ch.META_RUN) or {}
    summary = info.metadata.get(ch.META_SUMMARY)
    if run:
        what = ", ".join(f"{k} {run[k]}" for k in ("backend", "controller") if run.get(k))
        lines.append(f"  task: {run.get('task', '?')} ({run.get('task_file', '?')})" + (f", {what}" if what else ""))
        versions = run.get("versions") or {}
        git = run.get("git_commit") or "no git checkout"
        lines.append(f"  recorded: {run.get('start_utc', '?')} by fondue {versions.get('fondue', '?')} ({git})")
        lines.append(f"  command: {run.get('command_line', '?')}")
    start = info.start_ns
    if start is not None:
        lines.append(f"  time: {time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime(start / 1e9))} UTC, "
                     f"duration {info.duration_s:.3f} s")
    if summary and summary.get("ended") not in (None, "closed"):
        lines.append(f"  ended: {summary['ended']}")
    arms = (summary or {}).get("arms") or (info.recovered or {}).get("arms") or {}
    arm_names = run.get("arms") or list(arms)
    if arm_names:
        lines.append(f"  arms: {', '.join(arm_names)}")
    steps = (summary or {}).get("steps") if summary else (info.recovered or {}).get("steps")
    if steps:
        lines.append("  steps:")
        for s in steps:
            outcome = "running when the log ends" if s.get("ok") is None else ("ok" if s["ok"] else "FAILED")
            dur = f"{s['duration_s']:.3f} s" if s.get("duration_s") is not None else ""
            reason = f": {s['reason']}" if s.get("reason") else ""
            lines.append(f"    {s['name']:<12} {outcome}{reason} {dur}".rstrip())
    if any((a.get("position_error_m") or {}).get("median") is not None for a in arms.values()):
        lines.append("  tracking error:        position (mm) median / p95 / max / final"
                     "     orientation (rad) median / max / final")
        for name, a in arms.items():
            pe, oe = a.get("position_error_m", {}), a.get("orientation_error_rad", {})
            if pe.get("median") is None:
                lines.append(f"    {name:<10} no tracked samples")
                continue
            peak = (f"   peak torque {a['peak_torque_fraction'] * 100:.0f} % of limits"
                    if "peak_torque_fraction" in a else "")
            lines.append(f"    {name:<10} {_mm(pe.get('median'))} / {_mm(pe.get('p95'))} / {_mm(pe.get('max'))}"
                         f" / {_mm(pe.get('final'))}     {_rad(oe.get('median'))} / {_rad(oe.get('max'))} / "
                         f"{_rad(oe.get('final'))}{peak}")
    temps = (summary or {}).get("temperatures") or {}
    for sensor, tt in temps.items():
        lines.append(f"  temperature {sensor}: {tt['min_c']:.1f} .. {tt['max_c']:.1f} °C, last {tt['last_c']:.1f} °C")
    errors = (summary or {}).get("errors") if summary else (info.recovered or {}).get("errors")
    if errors:
        lines.append(f"  errors ({len(errors)}):")
        for e in errors[:20]:
            t = f"t={e['t_s']:.3f} s " if e.get("t_s") is not None else ""
            msg = e["message"] if "kind" not in e else f"{e['kind']}: {e['message']}"
            lines.append(f"    {t}{msg}")
    elif summary is not None or info.recovered is not None:
        lines.append("  errors: none")
    cams = info.cameras
    if cams:
        lines.append("  cameras:                images     rate (Hz)   size")
        for cam in cams:
            size = f"{cam.width}×{cam.height}" if cam.width and cam.height else "-"
            for kind in (*ch.CAMERA_IMAGES, ch.CALIBRATION):
                c = cam.images.get(kind)
                if c is None:
                    continue
                rate = f"{c.rate_hz:9.2f}" if c.rate_hz is not None else "        -"
                lines.append(f"    {cam.name + ' ' + kind:<20} {c.messages:>9}  {rate}    {size}")
        labels = info.metadata.get(ch.META_SEGMENTATION)
        if labels:
            names = [f"{k}: {v}" for k, v in sorted(labels.items(), key=lambda kv: _label(kv[0]))]
            lines.append(f"  segmentation labels ({len(names)}): " + ", ".join(names[:12])
                         + (f", ... and {len(names) - 12} more" if len(names) > 12 else ""))
    lines.append("  channels:")
    width = max((len(c.topic) for c in info.channels), default=10)
    for c in info.channels:
        rate = f"{c.rate_hz:9.1f} Hz" if c.rate_hz is not None else "        - Hz"
        lines.append(f"    {c.topic:<{width}}  {c.messages:>9}  {rate}  {c.schema}")
    return "\n".join(lines)
