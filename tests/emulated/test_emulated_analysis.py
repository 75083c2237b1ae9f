"""The emulated brick's trace analysis on traces whose answer is known (runs everywhere, no qemu needed)."""
from ev3bike.testing import emulated
from ev3bike.testing.emulated import ARM, X86_64, Syscall, Trace

M = 4           # the guest's marker fd


def _mark(count, code, abi=ARM):
    if abi is ARM:
        return Syscall(count, abi.lseek, M, 0, code, 0, 0)
    return Syscall(count, abi.lseek, M, code, 0, 0, 0)


def test_missing_names_what_is_absent_and_the_setup_script(tmp_path):
    why = emulated.missing(str(tmp_path))    # an empty cache: nothing is there
    assert why is not None and "\n" not in why
    # qemu-arm may be absent too; either way the line names the fix.
    assert "setup.sh" in why or "apt-get install qemu-user" in why


def test_ticks_are_cut_between_the_clocks_leave_and_its_next_enter():
    syscalls = [Syscall(100, 322, 0, 0, 0, 0, 0),                           # start-up
                _mark(1000, emulated.CLOCK_LEAVE),
                Syscall(1500, ARM.pread64, 7, 0, 32, 0, 0),                # a tick's read
                _mark(3000, emulated.CLOCK_ENTER), _mark(3100, emulated.CLOCK_LEAVE),
                _mark(7100, emulated.CLOCK_ENTER)]
    trace = Trace(syscalls, 8000)
    segs = emulated.tick_segments(trace, M)
    assert [trace.syscalls[b].count - trace.syscalls[a].count for a, b in segs] == [2000, 4000]
    # Another fd, or an x86-64 lseek read as ARM, is no marker.
    assert emulated.tick_segments(Trace([_mark(1, 2, X86_64), _mark(5, 1, X86_64)], 9), M) == []
    assert len(emulated.tick_segments(Trace([_mark(1, 2, X86_64), _mark(5, 1, X86_64)], 9), M, X86_64)) == 1


def test_parts_go_to_the_innermost_marked_part_and_the_rest_to_other():
    base = emulated.PART_BASE
    syscalls = [_mark(0, emulated.CLOCK_LEAVE),
                _mark(10, base + 0), _mark(40, base + 1),       # part 0 ("reads"): 30
                _mark(50, base + 2),                              # part 1 ("estimator") ...
                _mark(60, base + 0), _mark(65, base + 1),        # ... with "reads" inside: 5
                _mark(100, base + 3),                             # estimator: 10 + 35 = 45
                _mark(120, emulated.CLOCK_ENTER)]
    got, calls = emulated.split_parts(Trace(syscalls, 200), 0, len(syscalls) - 1, M, ["reads", "estimator"])
    assert dict(got) == {"other": 10 + 10 + 20, "reads": 35, "estimator": 45}
    assert dict(calls) == {"reads": 2, "estimator": 1}


def test_calibration_takes_the_loop_out_of_a_markers_cost():
    n = emulated.CAL_LOOPS
    marks = [(0, 900), (n * 5, 901),                      # the empty loop: 5 per pass
             (1000000, 902), (1000000 + n * (5 + 300), 903),
             (2000000, 904), (2000000 + n * (5 + 80), 905),
             (3000000, 990), (3000120, 991),
             (4000000, 906), (4000000 + n * (5 + 400), 907)]
    trace = Trace([_mark(c, k) for c, k in marks], 5000000)
    cal = emulated.calibration(trace, M)
    assert cal == {"marker": 300.0, "call": 80.0, "wrapped": 400.0, "inside": 120.0}
