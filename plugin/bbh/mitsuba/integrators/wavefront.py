"""Wavefront compaction for the bounce loop: once enough paths have ended, the live ones are
gathered into dense arrays, so later bounces trace and shade only those.

Random numbers stay tied to their path: the sampler always advances at full width (as
Mitsuba's own loop does), and a compacted wavefront gathers its lanes' samples by path index.
So compaction changes neither the numbers a path consumes nor the image.
"""
from __future__ import annotations

# Compact when at most this fraction of the wavefront is live (the gather costs about one bounce
# of state traffic; below this the saved tracing and shading outweigh it).
COMPACT_BELOW = 0.6
MIN_WIDTH = 4096  # not worth it for tiny wavefronts


class Wavefront:
    def __init__(self, mi, dr):
        self.mi, self.dr = mi, dr
        self.lane = None      # path index of each live lane, None while the wavefront is full
        self.L_full = None
        self.valid_full = None

    def worth_compacting(self, active) -> bool:
        dr = self.dr
        width = dr.width(active)
        if width < MIN_WIDTH:
            return False
        return dr.count(active)[0] <= COMPACT_BELOW * width

    def _flush(self, L, valid):
        dr, mi = self.dr, self.mi
        if self.L_full is None:
            n = dr.width(L) if self.lane is None else None
            self.L_full = dr.zeros(mi.Spectrum, n)
            self.valid_full = dr.zeros(mi.Bool, n)
            self.lane = dr.arange(mi.UInt32, n)
        dr.scatter_add(self.L_full, L, self.lane)
        dr.scatter(self.valid_full, mi.Bool(True), self.lane, valid)
        dr.eval(self.L_full, self.valid_full)  # scatter targets must not stay dirty into the film's kernels

    def compact(self, active, L, valid, state: list) -> list:
        dr = self.dr
        self._flush(L, valid)
        idx = dr.compress(active)
        self.lane = dr.gather(type(self.lane), self.lane, idx)
        return [dr.gather(type(x), x, idx) for x in state]

    def samples(self, sampler, nee: bool):
        """(emitter 2-D sample or None, BSDF 1-D, BSDF 2-D, roulette 1-D) for the live lanes."""
        dr, mi = self.dr, self.mi
        s_em = sampler.next_2d() if nee else None
        s1, s2, s_rr = sampler.next_1d(), sampler.next_2d(), sampler.next_1d()
        if self.lane is None:
            return s_em, s1, s2, s_rr
        values = [s for s in (s_em, s1, s2, s_rr) if s is not None]
        dr.schedule(*values)
        sampler.schedule_state()
        dr.eval()
        got = [dr.gather(type(s), s, self.lane) for s in values]
        if not nee:
            got.insert(0, None)
        return tuple(got)

    def finish(self, L, valid):
        """Full-size radiance and validity (unchanged when the wavefront never compacted)."""
        if self.L_full is None:
            return L, valid
        self._flush(L, valid)
        return self.L_full, self.valid_full
