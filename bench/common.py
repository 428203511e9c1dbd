"""Shared bits of the benchmark scripts: the row format scripts/bench.sh
collects, and the machine description."""
import os
import platform


def row(figure: str, target: str, value: str, ok: bool | None) -> str:
    verdict = "n/a" if ok is None else ("pass" if ok else "FAIL")
    line = f"{figure} | {target} | {value} | {verdict}"
    print(line, flush=True)
    return line


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()} {platform.release()}"


def cpu_ticks():
    """The machine's CPU time counters (``/proc/stat`` first line: user nice system idle iowait
    irq softirq steal ...), or None where there is no /proc."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def steal_share(before, after):
    """The share of all CPU time between two :func:`cpu_ticks` readings that the hypervisor
    took (steal, the 8th counter): on a VM this says whether a timing measured the code or the
    host. None without both readings."""
    if not before or not after or len(before) < 8 or len(after) < 8:
        return None
    d = [b - a for a, b in zip(before, after)]
    total = sum(d[:8])
    return d[7] / total if total > 0 else None
