import sys, re, subprocess, collections, json
sys.path.insert(0,'.')
import line_profile as L
d, want = sys.argv[1], sys.argv[2]   # want: generated-module line number
inside, ext, syms, internal = L.kernel_total(f'{d}/cg_debug.out.1', f'{d}/kernel.o')
out = subprocess.run(['objdump', '-d', '--no-show-raw-insn', '-j', '.ltext', f'{d}/kernel.o'], capture_output=True, text=True).stdout
ins = {}
for ln in out.splitlines():
    m = re.match(r'\s*([0-9a-f]+):\s+(.*)', ln)
    if m: ins[int(m.group(1), 16)] = m.group(2).strip()
offs = sorted(inside)
chains = L.lines_of(f'{d}/kernel.o', offs)
c = collections.Counter()
for o in offs:
    ch = chains.get(o, [])
    if ch and ch[-1].endswith(':' + want):
        c[ins.get(o, '?').split()[0]] += inside[o]
print(sum(c.values())); print(c.most_common(15))
