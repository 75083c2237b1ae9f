"""The resident program's stdout for tests that act between rides."""
import io


class OnPrompt(io.StringIO):
    """The program's stdout; ``action(n)`` runs when it asks for Enter the n-th time."""

    def __init__(self, action):
        io.StringIO.__init__(self)
        self.action = action
        self.asked = 0

    def write(self, text):
        if text.startswith("Press Enter"):
            self.asked += 1
            self.action(self.asked)
        return io.StringIO.write(self, text)
