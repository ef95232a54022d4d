import sys, re, subprocess, collections
sys.path.insert(0,'.')
import line_profile as L
for d in sys.argv[1:]:
    for build, obj in (('production','kernel.o.prod'), ('debug','kernel.o')):
        inside, ext, syms, internal = L.kernel_total(f'{d}/cg_{build}.out.1', f'{d}/{obj}')
        out = subprocess.run(['objdump', '-d', '--no-show-raw-insn', '-j', '.ltext', f'{d}/{obj}'], capture_output=True, text=True).stdout
        ins = {}
        for ln in out.splitlines():
            m = re.match(r'\s*([0-9a-f]+):\s+(.*)', ln)
            if m: ins[int(m.group(1), 16)] = m.group(2).strip()
        tot=sum(inside.values())
        op=lambda o: ins.get(o,'?').split()[0]
        ar=sum(ir for o,ir in inside.items() if op(o) in ('vmulpd','vaddpd','vsubpd'))
        sc=sum(ir for o,ir in inside.items() if op(o) in ('vmulsd','vaddsd','vsubsd'))
        st=sum(ir for o,ir in inside.items() if '(%rsp)' in ins.get(o,''))
        print(d.split('/')[-1], build, f'total {tot:,} packed arith {ar/tot:.1%} scalar arith {sc/tot:.1%} stack {st/tot:.1%}')
