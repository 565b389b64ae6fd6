"""The files of a run folder as a run writes them, at a cost per generation that does not grow
with the run (docs/formats.md has the formats).

- history.jsonl: append-only, a header line and then one line per generation. The checkpoint
  says how many of its bytes are the run's, so a line torn by a kill, or one appended by a
  generation whose checkpoint never came, is ignored on resume and cut when the run goes on.
- checkpoint.json: what resume needs besides the history (population, generator state, best),
  and that byte count; written last, atomically, so a kill loses at most the generation under
  way.
- best.json and best-ever.json after every generation; history.json and fitness.png, which hold the whole history
  and so cost more the longer the run, after every generation while it is short, then at a
  schedule that keeps their share of the writing bounded (summary_due), and when the run ends.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .fileio import remove_temporaries, write_bytes_atomic, write_json_atomic
from .genome import save_genome
from .png import encode_png, render_fitness_graph

HISTORY_LINES = "history.jsonl"
HISTORY_SUMMARY = "history.json"
BEST_FILE = "best.json"
BEST_EVER_FILE = "best-ever.json"
GRAPH = "fitness.png"
CHECKPOINT_FILE = "checkpoint.json"
"""The file of a run folder that Resume reads."""
OUTPUTS = (HISTORY_LINES, HISTORY_SUMMARY, BEST_FILE, BEST_EVER_FILE, GRAPH, CHECKPOINT_FILE)
"""The files RunFiles writes into a run folder, in that order."""
LINES_FORMAT = "creeper-history-lines"
LINES_VERSION = 1
SUMMARY_EVERY_GENERATION = 16
"""The first generations after each of which the summaries are rewritten (a power of two). A
rewrite costs some 30 ms of CPU at 150 generations, which workers on the same cores lose."""


class HistoryError(ValueError):
    """A history.jsonl that does not hold what its checkpoint says; str() says why."""


def summary_due(generations: int) -> bool:
    """Whether history.json and fitness.png are rewritten after `generations` generations: after
    each of the first 16, then after every 2nd up to 32, every 4th up to 64, and so on, so
    they are never more than 1/8 of the run behind and cost a bounded share per generation."""
    step = 1 << max(generations.bit_length() - SUMMARY_EVERY_GENERATION.bit_length() + 1, 0)
    return generations % step == 0


def _header(run) -> bytes:
    return _line({"format": LINES_FORMAT, "version": LINES_VERSION, "model": run.model.name,
                  "population": run.settings.population})


def _generation_line(generation: int, fitness: np.ndarray, summary: dict | None) -> bytes:
    return _line({"generation": generation, "best": float(fitness.max()),
                  "mean": float(fitness.mean()), "fitness": fitness.tolist(),
                  "summary": summary})


def _line(obj) -> bytes:
    return (json.dumps(obj, separators=(",", ":")) + "\n").encode("utf-8")


class RunFiles:
    """Writes a run's folder: begin() once (a new run, or one going on from its checkpoint),
    generation() after each generation, end() when the run stops for any reason."""

    def __init__(self, out: str):
        self.out = out
        self.size = None
        """Bytes of history.jsonl that are the run's."""
        self.summarised = None
        """Generations in history.json and fitness.png as last written."""

    def _path(self, name: str) -> str:
        return os.path.join(self.out, name)

    def begin(self, run) -> None:
        """Write every file anew from `run`: history.jsonl holds exactly its generations."""
        os.makedirs(self.out, exist_ok=True)
        remove_temporaries(self.out, OUTPUTS)       # of a run killed while it wrote
        data = _header(run) + b"".join(_generation_line(g, h, summary) for g, (h, summary)
                                        in enumerate(zip(run.history, run.summaries), 1))
        write_bytes_atomic(self._path(HISTORY_LINES), data)
        self.size = len(data)
        self._summaries(run)
        self._best_and_checkpoint(run)

    def generation(self, run) -> None:
        """Record the generation `run` has just finished (its last in run.history)."""
        line = _generation_line(len(run.history), run.history[-1], run.summaries[-1])
        fd = os.open(self._path(HISTORY_LINES), os.O_WRONLY | getattr(os, "O_BINARY", 0))
        try:
            # At the run's length, not the file's end: past it may lie the torn line of a write
            # that failed (a full disk, say) in this process.
            os.lseek(fd, self.size, os.SEEK_SET)
            os.write(fd, line)
            os.ftruncate(fd, self.size + len(line))
            os.fsync(fd)
        finally:
            os.close(fd)
        self.size += len(line)
        if summary_due(len(run.history)):
            self._summaries(run)
        self._best_and_checkpoint(run)

    def end(self, run) -> None:
        """Bring the summaries up to date with the checkpoint."""
        if self.size is not None and self.summarised != len(run.history):
            self._summaries(run)

    def _summaries(self, run) -> None:
        write_json_atomic(self._path(HISTORY_SUMMARY), run.history_dict())
        write_bytes_atomic(self._path(GRAPH), encode_png(render_fitness_graph(run.history)))
        self.summarised = len(run.history)

    def _best_and_checkpoint(self, run) -> None:
        for name, genome in ((BEST_FILE, run.best_genome()), (BEST_EVER_FILE, run.best_ever_genome())):
            if genome is not None:
                save_genome(genome, self._path(name))
            elif os.path.exists(self._path(name)):
                os.remove(self._path(name))   # an overwritten run's champion, not this run's
        history = {"file": HISTORY_LINES, "generations": len(run.history), "bytes": self.size}
        write_json_atomic(self._path(CHECKPOINT_FILE), run.checkpoint(history))


def read_history(folder: str, ref, population: int) -> tuple[list, list]:
    """The fitness lists and summaries (style.summarize) of the generations a checkpoint's
    `history` reference names: the first ref["bytes"] bytes of the history.jsonl in `folder`
    (what lies beyond is not the run's)."""
    if not (isinstance(ref, dict) and ref.get("file") == HISTORY_LINES
            and isinstance(ref.get("generations"), int) and isinstance(ref.get("bytes"), int)
            and ref["generations"] >= 0 and ref["bytes"] >= 0):
        raise HistoryError(f"\"history\" must name {HISTORY_LINES}, its generations and bytes")
    path = os.path.join(folder, HISTORY_LINES)
    try:
        with open(path, "rb") as f:
            data = f.read(ref["bytes"])
    except OSError as e:
        raise HistoryError(f"{path}: cannot read the run's history: {e.strerror or e}") from None
    if len(data) < ref["bytes"]:
        raise HistoryError(f"{path} holds {len(data)} bytes, its checkpoint says "
                           f"{ref['bytes']}: it was cut short or replaced")
    lines = data.split(b"\n")
    if lines[-1]:
        raise HistoryError(f"{path}: its checkpoint's length ends inside a line")
    try:
        header, *rows = [json.loads(line) for line in lines[:-1]]
    except (ValueError, UnicodeDecodeError) as e:
        raise HistoryError(f"{path}: not a history of lines ({e})") from None
    if not (isinstance(header, dict) and header.get("format") == LINES_FORMAT):
        raise HistoryError(f"{path}: not a Creeper history (expected \"format\": "
                           f"\"{LINES_FORMAT}\" on its first line)")
    if header.get("version") != LINES_VERSION or header.get("population") != population:
        raise HistoryError(f"{path}: version {header.get('version')!r} of population "
                           f"{header.get('population')!r}, not a history of this run")
    if len(rows) != ref["generations"]:
        raise HistoryError(f"{path} holds {len(rows)} generations within its checkpoint's "
                           f"length, which says {ref['generations']}")
    for generation, row in enumerate(rows, 1):
        if not (isinstance(row, dict) and row.get("generation") == generation):
            raise HistoryError(f"{path}:{generation + 1}: expected generation {generation}")
    return [row.get("fitness") for row in rows], [row.get("summary") for row in rows]
