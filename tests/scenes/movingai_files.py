"""Small maps and scenarios in the MovingAI benchmark format, written by the tests themselves.

The format (movingai.com/benchmarks/formats.html): a .map is the header lines `type octile`,
`height H`, `width W`, `map`, then H rows of W cells ('.', 'G', 'S' passable; '@', 'O', 'T', 'W'
blocked). A .scen is `version 1`, then one agent a line:
`bucket<TAB>map<TAB>width<TAB>height<TAB>start_x<TAB>start_y<TAB>goal_x<TAB>goal_y<TAB>optimal_length`,
x the column and y the row from the top (map cells).
"""
from __future__ import annotations

from pathlib import Path

# 12 x 12: four rooms, every wall passed through one one-cell door (the cells marked in DOORS)
ROOM_12 = (
    "@@@@@@@@@@@@",
    "@....@.....@",
    "@....@..T..@",
    "@..........@",
    "@....@.....@",
    "@....@.....@",
    "@@.@@@@@@.@@",
    "@....@.....@",
    "@.G..@..S..@",
    "@..........@",
    "@....@.....@",
    "@@@@@@@@@@@@",
)
ROOM_12_DOORS = ((3, 5), (6, 2), (6, 9), (9, 5))      # (row, column) of the one-cell doors
# agents (start x, start y, goal x, goal y) in map cells: each passes at least one door
ROOM_12_AGENTS = ((2, 2, 8, 9), (8, 1, 2, 10), (9, 10, 2, 4))

# 18 wide, 6 high: two halls joined by one door in the 'T' wall at (row 3, column 8)
WIDE_18x6 = (
    "@@@@@@@@@@@@@@@@@@",
    "@.......T........@",
    "@.......T........@",
    "@................@",
    "@.......T........@",
    "@@@@@@@@@@@@@@@@@@",
)
WIDE_AGENTS = ((2, 2, 15, 3), (14, 4, 1, 1))


def map_text(rows, header: str | None = None) -> str:
    """The .map text of `rows` (a header from their size unless `header` is given)."""
    if header is None:
        header = f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n"
    return header + "\n".join(rows) + "\n"


def write_map(path: Path, rows, header: str | None = None) -> Path:
    """Write `rows` as a .map file; returns its path."""
    path.write_text(map_text(rows, header))
    return path


def octile(sx: int, sy: int, gx: int, gy: int) -> float:
    """Octile distance between two cells (the benchmark's optimal length on an open map)."""
    dx, dy = abs(gx - sx), abs(gy - sy)
    return max(dx, dy) + (2 ** 0.5 - 1) * min(dx, dy)


def write_scen(path: Path, map_name: str, rows, agents) -> Path:
    """Write a .scen for `agents` (start x, start y, goal x, goal y) on the map of `rows`."""
    lines = ["version 1"] + [f"{i // 10}\t{map_name}\t{len(rows[0])}\t{len(rows)}\t{sx}\t{sy}\t{gx}\t{gy}\t"
                             f"{octile(sx, sy, gx, gy):.8f}" for i, (sx, sy, gx, gy) in enumerate(agents)]
    path.write_text("\n".join(lines) + "\n")
    return path


def room_files(directory: Path) -> tuple[Path, Path]:
    """(.map, .scen) of ROOM_12 and ROOM_12_AGENTS in `directory`."""
    return (write_map(directory / "room-12.map", ROOM_12),
            write_scen(directory / "room-12.scen", "room-12.map", ROOM_12, ROOM_12_AGENTS))


def wide_files(directory: Path) -> tuple[Path, Path]:
    """(.map, .scen) of WIDE_18x6 and WIDE_AGENTS in `directory`."""
    return (write_map(directory / "wide-18-6.map", WIDE_18x6),
            write_scen(directory / "wide-18-6.scen", "wide-18-6.map", WIDE_18x6, WIDE_AGENTS))
