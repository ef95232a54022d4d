"""The dip trigger over damped sinusoids (session 24): for each damping ratio, the first
sub-step length (in ringing periods T_d) at which some phase gives a dip below zero with one
turning point inside the sub-step, fine at its three samples, that the trigger does not
select; "old" is the kept kernel's parabola test, "new" the near-zero test of 642d362 (not kept).

    python benchmarks/results/ab_session24/dip_trigger_scan.py   # ~1 min
"""
import numpy as np
def trig_old(f0,fm,f1,tol=0):
    b=f1-f0; c2=f0-2*fm+f1
    if not (c2>0 and abs(b)<=4*c2): return False
    var=max(f0,fm,f1)-min(f0,fm,f1)
    return not (var<=tol or fm-b*b/(8*c2)>=0.25*var)
def trig_new(f0,fm,f1,tol=0):
    b=f1-f0; c2=f0-2*fm+f1
    var=max(f0,fm,f1)-min(f0,fm,f1)
    if var<=tol: return False
    if min(f0,fm,f1)>=0.25*var and not (c2>0 and abs(b)<=4*c2 and fm-b*b/(8*c2)<0.25*var): return False
    return True
for zeta in [0.0,0.1,0.2,0.3,0.5,0.7,0.8,0.9,0.95]:
    wd=2*np.pi; w0=wd/np.sqrt(1-zeta**2); al=zeta*w0
    res={}
    for name,tr in (("old",trig_old),("new",trig_new)):
        first=None
        for k in np.arange(0.02,0.60,0.01):
            miss=False
            for phi in np.linspace(0,2*np.pi,200,endpoint=False):
                for t0 in np.linspace(0,3,7):  # start later in the decay (scale-free: only shape matters)
                    s=np.linspace(0,k,801)
                    g=np.exp(-al*(s+t0))*np.cos(wd*(s+t0)+phi)
                    dg=np.diff(g)
                    tp=np.sum(np.diff(np.sign(dg))!=0)
                    if tp!=1: continue
                    i=np.argmin(g)
                    if i==0 or i==len(s)-1: continue
                    c=-g[i]-1e-6*np.ptp(g)   # minimum just below zero
                    f=g+c
                    f0,fm,f1=f[0],f[400],f[-1]
                    if min(f0,fm,f1)<0: continue
                    if not tr(f0,fm,f1): miss=True; break
                if miss: break
            if miss: first=k; break
        res[name]=first
    print("zeta %.2f first miss at dt/Td: old %s new %s"%(zeta,res["old"],res["new"]))
