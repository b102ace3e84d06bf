"""Seed lists on the benchmarks' command lines."""


def parse_seeds(text: str) -> list[int]:
    """``"0,3,5"`` or ``"0-9"`` (or a mix) -> the seeds."""
    seeds = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        seeds += list(range(int(low), int(high) + 1)) if high else [int(low)]
    return seeds
