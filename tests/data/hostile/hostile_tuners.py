"""Hostile third-party tuners for the fault-injection tests: each breaks the ask/tell protocol in
one way (tests/test_fault_injection.py installs them through the stewart_gym.tuners group)."""

import threading

import numpy as np


class _Base:
    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        return self.rng.uniform(-1, 1, (4, 12))

    def tell(self, actions, costs) -> None:
        pass


class _Exit(_Base):
    def ask(self):
        raise SystemExit(0)


class _Interrupt(_Base):
    def ask(self):
        raise KeyboardInterrupt


class _BadTell(_Base):
    def tell(self, actions, costs):
        raise RuntimeError("tell exploded")


class _Empty(_Base):
    def ask(self):
        return np.zeros((0, 12))


class _Locked(_Base):
    def __init__(self, seed: int):
        super().__init__(seed)
        self.lock = threading.Lock()


def exits(seed):
    return _Exit(seed)


def interrupts(seed):
    return _Interrupt(seed)


def bad_tell(seed):
    return _BadTell(seed)


def bad_factory(seed):
    return {}["missing option"]


def empty(seed):
    return _Empty(seed)


def locked(seed):
    return _Locked(seed)


def plain(seed):
    return _Base(seed)


ENTRY_POINTS = {
    "h-exit": "hostile_tuners:exits",
    "h-interrupt": "hostile_tuners:interrupts",
    "h-tell": "hostile_tuners:bad_tell",
    "h-factory": "hostile_tuners:bad_factory",
    "h-empty": "hostile_tuners:empty",
    "h-lock": "hostile_tuners:locked",
    "h-missing": "no_such_module_anywhere:make",
    "cmaes": "hostile_tuners:plain",  # named like a built-in tuner
}
