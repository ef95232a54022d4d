import os
if os.environ.get("PWLSIM_NOALIAS") == "1":
    import numba.core.cpu as _cpu
    _fin = _cpu.CPUTargetOptions.finalize
    def _finalize(self, flags, options):
        _fin(self, flags, options)
        flags.noalias = True
    _cpu.CPUTargetOptions.finalize = _finalize
