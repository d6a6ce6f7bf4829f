import json,sys
rows={}
for p in sys.argv[1:]:
    d=json.load(open(p))
    tag=p.split('/')[-1].replace('.json','')
    for r in d['runs']:
        c=r['controller']
        if c=='rollout': c='rollout@'+tag
        rows.setdefault(r['flow_vph'],{})[c]=(r['delay_mean_s'],r['collided'],r['unserved'])
ctrls=sorted({c for v in rows.values() for c in v})
print('flow', ' '.join(f'{c[:22]:>22}' for c in ctrls))
for f in sorted(rows):
    v=rows[f]; base=v.get('vics',(1,))[0]
    print(int(f),' '.join(f"{v[c][0]:8.4f}({v[c][0]/base:5.3f}){v[c][1]:2d}" if c in v else ' '*22 for c in ctrls))
