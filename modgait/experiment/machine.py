"""What the experiment ran on, and figures quoted from the other benchmarks' docs."""

from __future__ import annotations

import os
import platform
import re
from datetime import UTC, datetime
from pathlib import Path


def machine_info() -> dict[str, str]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpus": str(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()),
        "cpu_model": model or platform.processor() or "unknown",
        "python": platform.python_version(),
        "system": f"{platform.system()} {platform.release()}",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def quote_table(md_path: Path, heading: str) -> str | None:
    """The first Markdown table after the first heading containing `heading` (case-
    insensitive) in `md_path`, or None (file or section missing)."""
    try:
        lines = md_path.read_text().splitlines()
    except OSError:
        return None
    start = next((k for k, line in enumerate(lines)
                  if line.startswith("#") and heading.lower() in line.lower()), None)
    if start is None:
        return None
    table: list[str] = []
    for line in lines[start + 1:]:
        if line.startswith("#") and not table:
            return None  # next section began without a table
        if line.startswith("|"):
            table.append(line)
        elif table:
            break
    return "\n".join(table) if table else None


def parse_iso(stamp: str | None) -> datetime | None:
    if not stamp:
        return None
    try:
        return datetime.fromisoformat(re.sub(r"Z$", "+00:00", stamp))
    except ValueError:
        return None
