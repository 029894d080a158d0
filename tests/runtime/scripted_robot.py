"""A scripted robot for the runtime tests: moves a ManualClock by fixed stage durations and fails
chosen (action, n-th call) pairs. Shared by test_controller.py and test_faults_extra.py."""

DURATION = {"inflate_approach": 1.25, "re_approach": 0.41, "swallow": 0.73, "retract_reinflate": 0.2,
            "descend": 0.98, "place": 4.36, "home": 1.88}
TICKS = {"deflate": (10, 0.1), "snap_off": (19, 0.033)}  # frames per watched stage, seconds per frame


class ScriptedRobot:
    """Moves a ManualClock by fixed durations; fails the listed (action, call number) pairs."""

    def __init__(self, clock, fail=(), place_result=None):
        self.clock = clock
        self.fail = set(fail)
        self.calls = []
        self.place_result = place_result

    def new_cycle(self, fail) -> None:
        """Start another cycle on the same robot: new failures, call counts from zero."""
        self.fail, self.calls = set(fail), []

    def _do(self, action):
        self.calls.append(action)
        if (action, self.calls.count(action)) in self.fail:
            raise RuntimeError(f"{action} jammed")

    def _move(self, action):
        self._do(action)
        self.clock.advance(DURATION[action])

    def _watched(self, action, should_stop):
        self._do(action)
        ticks, period = TICKS[action]
        for _ in range(ticks):
            self.clock.advance(period)
            if should_stop():
                return

    def inflate_approach(self, point): self._move("inflate_approach")
    def re_approach(self, point): self._move("re_approach")
    def swallow(self): self._move("swallow")
    def deflate(self, should_stop): self._watched("deflate", should_stop)
    def snap_off(self, should_stop): self._watched("snap_off", should_stop)
    def retract_reinflate(self): self._move("retract_reinflate")
    def descend(self): self._move("descend")
    def home(self): self._move("home")

    def place(self):
        self._move("place")
        return self.place_result
