"""A progress bar that plays Ctrl-C, shared by the resume tests."""

from jaxdpi.runner import Progress


def interrupting(after: int):
    """A Progress whose ``after``-th update (after that chunk's checkpoint) is a Ctrl-C."""

    class Bar(Progress):
        calls = 0

        def update(self, done):
            super().update(done)
            Bar.calls += 1
            if Bar.calls == after:
                raise KeyboardInterrupt

    return Bar
