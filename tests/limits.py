"""Time limits of the tests, in seconds, each named for what it waits on.

They are set for a machine four times slower than the one the suite was timed on, and
loaded (CI runs on two shared cores): a limit is there to end a hang, not to measure
speed (speed is measured in ``make bench``). pytest-timeout ends any test that runs past
``TEST_S`` (pyproject.toml).
"""

#: A CLI process on a handful of frames (typically 5-40 s here).
PROCESS_S = 600
#: The first finished task of a run started in the background (typically 5-20 s).
FIRST_TASK_S = 600
#: A run stopping after a signal, its workers stopped (typically 2-10 s).
STOP_S = 240
#: Worker processes exiting once their parent has (typically under 1 s).
WORKER_EXIT_S = 60
#: A short helper process: a doctor, an import, a render of one frame (typically 1-20 s).
SHORT_S = 300
