"""Report section: the date, the versions and the machine the report was made on."""

from __future__ import annotations

import datetime as _dt

from rrr_drake.document import Section, Table


def section_environment(extra: dict[str, str] | None = None) -> Section:
    """Date, versions (:func:`rrr_drake.bench.versions`), machine, and ``extra`` rows."""
    from rrr_drake.bench import machine_info, versions

    m = machine_info()
    rows = [["date", _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")]]
    rows += [[k, v] for k, v in versions().items()]
    rows.append(["machine", f"{m['cpu']}, {m['cores']} cores"])
    rows += [[k, v] for k, v in (extra or {}).items()]
    s = Section("environment", "Environment")
    s.blocks.append(Table(["what", "value"], rows))
    return s
