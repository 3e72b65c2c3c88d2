"""Signals and child processes of the `twirl` command line: an interrupt
becomes a flag that the work checks between points, and `twirl paper`'s
figures run in children that the parent can stop cleanly."""
import signal


class _Signals:
    """SIGINT and SIGTERM only raise a flag; the trace loop raises
    KeyboardInterrupt at its next point.  Raising inside the handler could
    land in the middle of a numba call, which turns it into a SystemError."""
    pending = False

    @classmethod
    def handler(cls, signum, frame):
        if cls.pending:  # a second signal: stop now
            raise KeyboardInterrupt
        cls.pending = True

    @classmethod
    def check(cls):
        if cls.pending:
            raise KeyboardInterrupt


def _raise_interrupt(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the unwinding is under way
    raise KeyboardInterrupt


def _child_signals():
    # a child of `_Side`: Ctrl-C reaches the whole process group, and the
    # parent alone decides; its SIGTERM unwinds the child, so that the
    # output being written is removed, not left as a temporary file
    _Side.child = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise_interrupt)


class _Side:
    """Calls run in child processes, one each (or, when not `parallel`, in
    this one when their result is asked for); the parent keeps answering
    signals while it waits, and stops the children if it stops early.

    Not a multiprocessing.Pool: on terminate() it replaces workers that
    die, and a worker stopped outside its task could block for ever in the
    pool's queues as it exited, and Pool.terminate() with it (seen under
    load).  A child here sends one result through its own pipe."""

    child = False  # set in the children
    GRACE_S = 5.0  # for a stopped child to unwind (its temporary file goes)

    def __init__(self, parallel):
        self.parallel = parallel
        self.jobs = []

    def __enter__(self):
        return self

    def submit(self, f, args):
        if not self.parallel:
            return (f, args)
        import multiprocessing
        ctx = multiprocessing.get_context("fork")
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_child_run, args=(send, f, args))
        proc.start()
        send.close()
        self.jobs.append((proc, recv))
        return self.jobs[-1]

    def result(self, job):
        if not self.parallel:
            return job[0](*job[1])
        proc, recv = job
        while not recv.poll(0.1):
            _Signals.check()
            if not proc.is_alive() and not recv.poll():
                self._ended(proc)
        # a signal to the whole process group (timeout, docker stop) ends
        # the child too, which closes its pipe unsent: that readable pipe
        # is no result, and recv() raised EOFError with a traceback
        _Signals.check()
        try:
            ok, value = recv.recv()
        except EOFError:
            self._ended(proc)
        proc.join()
        if not ok:
            raise value
        return value

    @staticmethod
    def _ended(proc):
        """A child gone without a result: stopped by a signal (it unwinds
        and exits 130, or was killed) is an interrupt, else an error."""
        proc.join()
        _Signals.check()
        if proc.exitcode in (130, -signal.SIGINT, -signal.SIGTERM):
            raise KeyboardInterrupt
        raise RuntimeError(f"a child process ended without a result (exit code "
                           f"{proc.exitcode})")

    def __exit__(self, kind, value, tb):
        import time
        procs = [p for p, _ in self.jobs]
        if kind is not None:
            for p in procs:
                if p.is_alive():
                    p.terminate()
        deadline = time.monotonic() + self.GRACE_S
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()) if kind is not None else None)
        for p in procs:
            if p.is_alive():
                p.kill()
                p.join()
        return False


def _child_run(send, f, args):
    """The body of a `_Side` child: f(*args), or the exception it raised,
    sent back once."""
    _child_signals()
    try:
        out = (True, f(*args))
    except BaseException as e:  # sent to the parent, which raises it
        out = (False, e if isinstance(e, Exception) else RuntimeError(repr(e)))
    try:
        send.send(out)
    except Exception as e:  # an exception that cannot be pickled
        send.send((False, RuntimeError(f"{type(out[1]).__name__}: {out[1]} ({e})")))
    send.close()
