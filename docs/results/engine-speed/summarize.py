import json,glob,statistics,sys
# usage: python3 summarize.py [DIR]  (DIR holds base_N.json / new_N.json; default: this round-1 folder)
D=sys.argv[1] if len(sys.argv)>1 else 'docs/results/engine-speed'
def load(f):
    d=json.load(open(f)); return {b['name'].split('/min_time')[0].replace('/iterations:1/real_time','').replace('/real_time',''):b for b in d['benchmarks']}
runs={'base':[load(f) for f in sorted(glob.glob(D+'/base_[0-9].json'))],'new':[load(f) for f in sorted(glob.glob(D+'/new_[0-9].json'))]}
names=list(runs['new'][0].keys())
keys=['samples/s','ms','peak_share','cpu_util','GFLOP/s','samples/s_if_dedicated','ms_if_dedicated','peak_share_if_dedicated']
for n in names:
    row=[]
    for k in keys:
        vb=[r[n][k] for r in runs['base'] if n in r and k in r[n]]; vn=[r[n][k] for r in runs['new'] if n in r and k in r[n]]
        if vb and vn:
            mb,mn=statistics.median(vb),statistics.median(vn)
            row.append(f"{k} {mb:.3g}->{mn:.3g} (x{mn/mb:.2f})")
    print(n, '; '.join(row))
for w in ['base','new']:
    v=[load(f)['BM_TrainSim/32']['samples/s'] for f in glob.glob(f'{D}/{w}_1t_*.json')]
    if v: print(w,'1 thread TrainSim samples/s', v)
