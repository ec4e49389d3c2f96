"""Progress of a run: a tqdm bar on a terminal, plain log lines otherwise (rank 0 only)."""
from __future__ import annotations

import sys
import time


class Progress:
    """Shows strain reached, stress, step size and Newton iterations; tqdm estimates time left."""

    LOG_EVERY = 0.1   # fraction of the end strain between two log lines when not on a terminal

    def __init__(self, scn, quiet: bool = False, stream=None):
        self.end = scn.loading.end_strain
        self.quiet = quiet
        self.stream = stream or sys.stdout
        self.bar = None
        self._next_log = 0.0
        self._t0 = time.perf_counter()
        self.name = scn.name
        if not quiet and self.stream.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=self.end, desc=scn.name, unit="strain", file=self.stream,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| strain {n:.4f}/{total:g} "
                                       "[{elapsed}<{remaining}] {postfix}")

    def update(self, row: dict):
        if self.quiet:
            return
        strain = row["strain"]
        text = f"s={row['stress'] / 1e6:.4g} MPa dt={row['dt']:.2e} s newton={row['newton_its']}"
        if self.bar is not None:
            self.bar.n = min(strain, self.end)
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.refresh()
        elif strain >= self._next_log * self.end - 1e-12:
            elapsed = time.perf_counter() - self._t0
            print(f"{self.name}: strain {strain:.4f}/{self.end:g} {text} elapsed {elapsed:.1f} s",
                  file=self.stream, flush=True)
            self._next_log += self.LOG_EVERY

    def close(self):
        if self.bar is not None:
            self.bar.close()
