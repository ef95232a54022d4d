import sys, collections, re, subprocess
sys.path.insert(0, '.')
import line_profile as L
d = sys.argv[1]
inside, ext, syms, internal = L.kernel_total(d + '/cg_production.out.1', d + '/kernel.o.prod')
tot = sum(inside.values())
# disassemble
out = subprocess.run(['objdump', '-d', '--no-show-raw-insn', '-j', '.ltext', d + '/kernel.o.prod'], capture_output=True, text=True).stdout
ins = {}
for ln in out.splitlines():
    m = re.match(r'\s*([0-9a-f]+):\s+(.*)', ln)
    if m:
        ins[int(m.group(1), 16)] = m.group(2).strip()
cls = collections.Counter()
mn = collections.Counter()
miss = 0
for o, ir in inside.items():
    s = ins.get(o)
    if s is None:
        miss += ir; continue
    op = s.split()[0]
    mn[op] += ir
    if '(%rsp)' in s or '(%rbp)' in s:
        if op.startswith('mov') or op.startswith('vmov'):
            # direction: store if destination is stack
            parts = s.split(None, 1)[1]
            dst = parts.rsplit(',', 1)[-1]
            cls['stack store' if '(%rsp)' in dst or '(%rbp)' in dst else 'stack load'] += ir
        else:
            cls['stack operand (other)'] += ir
    elif op.startswith('j'):
        cls['jumps'] += ir
    elif op.startswith('cmp') or op.startswith('test') or op.startswith('vucomi') or op.startswith('ucomi'):
        cls['compares'] += ir
    elif op.startswith('v') and ('sd' in op or 'pd' in op):
        cls['fp vector/scalar'] += ir
    elif op.startswith('mov') or op.startswith('lea'):
        cls['int mov/lea (non-stack)'] += ir
    else:
        cls['other'] += ir
print('total run_kernel self', tot, 'unmapped', miss)
for k, v in cls.most_common(): print(f'{v:>12,} {100*v/tot:5.1f} % {k}')
print()
for k, v in mn.most_common(25): print(f'{v:>12,} {100*v/tot:5.1f} % {k}')
