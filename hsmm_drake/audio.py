"""The melody as sound: one tone per button press, written to a WAV file.

In the paper each button emitted its own sound when pressed (section IV, footnote 8). Here the
press events of :class:`hsmm_drake.systems.button_monitor.ButtonMonitor` (``(time, name)``
pairs) become a mono 16-bit WAV: at each press a sine tone of the button's pitch starts, shaped by
a short linear attack and a linear decay to silence at the end of ``tone_length``, so a listener
(or an FFT) can tell the buttons and the rhythm apart. Overlapping tones add up; the sum is scaled
down only if it would clip.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np
from scipy.io import wavfile

DEFAULT_BUTTON_TONES: dict[str, float] = {
    "button_white": 523.25,  # C5
    "button_red": 659.25,    # E5
    "button_blue": 783.99,   # G5
}
"""Pitch (Hz) per button model name: a C major triad, white-red-blue."""

TONE_AMPLITUDE = 0.5
"""Peak of one tone, as a fraction of 16-bit full scale."""

ATTACK = 0.01
"""s; linear rise at the start of every tone (avoids clicks)."""

DECAY = 0.1
"""s; linear fade to zero at the end of every tone (shortened for very short tones)."""


def tone(frequency: float, length: float, sample_rate: int = 22050) -> np.ndarray:
    """One enveloped sine tone of ``length`` s, peak :data:`TONE_AMPLITUDE` (float samples)."""
    n = max(int(round(length * sample_rate)), 0)
    t = np.arange(n) / sample_rate
    envelope = np.ones(n)
    n_attack = min(int(round(ATTACK * sample_rate)), n // 2)
    n_decay = min(int(round(DECAY * sample_rate)), n - n_attack)
    if n_attack > 0:
        envelope[:n_attack] = np.arange(n_attack) / n_attack
    if n_decay > 0:
        envelope[n - n_decay:] = np.arange(n_decay, 0, -1) / n_decay
    return TONE_AMPLITUDE * envelope * np.sin(2.0 * np.pi * frequency * t)


def write_melody_wav(path, events: Iterable[tuple[float, str]],
                     button_tones: dict[str, float] | None = None, sample_rate: int = 22050,
                     duration: float | None = None, tone_length: float = 0.3) -> Path:
    """Writes the melody of ``events`` to a mono 16-bit WAV file and returns its path.

    Args:
        path: output file (its folder is created if missing).
        events: ``(press time in s, button name)`` pairs, in any order, e.g.
            ``ButtonMonitor.press_events(context)``.
        button_tones: pitch in Hz per button name; default :data:`DEFAULT_BUTTON_TONES`.
        sample_rate: samples per second.
        duration: length of the file in s; default: until the last tone ends (``tone_length``
            if there is no event). Tones running past ``duration`` are cut.
        tone_length: s, length of each tone.

    Raises:
        ValueError: for an event whose button has no tone, a negative or non-finite press time,
            a non-positive tone frequency or one at or above the Nyquist frequency, or
            non-positive ``sample_rate``, ``tone_length`` or ``duration``.
    """
    tones = dict(DEFAULT_BUTTON_TONES if button_tones is None else button_tones)
    sample_rate = int(sample_rate)
    if sample_rate <= 0:
        raise ValueError(f"sample_rate: need a positive integer, got {sample_rate}")
    if not (np.isfinite(tone_length) and tone_length > 0):
        raise ValueError(f"tone_length: need a positive length in s, got {tone_length}")
    for name, frequency in tones.items():
        if not (np.isfinite(frequency) and 0 < frequency < sample_rate / 2):
            raise ValueError(
                f"button_tones: {name!r} has {frequency} Hz, need 0 < f < {sample_rate / 2} Hz "
                f"(half the sample rate)")
    events = [(float(t), str(name)) for t, name in events]
    for t, name in events:
        if name not in tones:
            raise ValueError(
                f"events: button {name!r} has no tone; known buttons: {sorted(tones)}")
        if not (np.isfinite(t) and t >= 0):
            raise ValueError(f"events: press time {t} of {name!r} is not a time >= 0")
    if duration is None:
        duration = max((t for t, _ in events), default=0.0) + tone_length
    elif not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: need a positive length in s, got {duration}")

    n_total = int(round(duration * sample_rate))
    signal = np.zeros(n_total)
    cache: dict[str, np.ndarray] = {}
    for t, name in events:
        samples = cache.get(name)
        if samples is None:
            samples = cache[name] = tone(tones[name], tone_length, sample_rate)
        start = int(round(t * sample_rate))
        stop = min(start + samples.size, n_total)
        if stop > start:
            signal[start:stop] += samples[:stop - start]
    peak = np.max(np.abs(signal), initial=0.0)
    if peak > 1.0:
        signal /= peak
    pcm = np.round(signal * 32767).astype(np.int16)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    wavfile.write(str(path), sample_rate, pcm)
    return path
