# The book's internal links: every relative link in docs/src and the
# README names a file that exists, every #anchor a heading in it (as
# mdbook makes anchors), and every chapter is in SUMMARY.md. Exits 1 on any
# miss (mdbook build itself does not fail on them).
import re, os, sys
root='docs/src'
def ids(path):
    out=set(); incode=False
    txt=open(path).read()
    # resolve includes
    def inc(m):
        p=os.path.normpath(os.path.join(os.path.dirname(path), m.group(1)))
        return open(p).read()
    txt=re.sub(r'\{\{#include ([^}]+)\}\}', inc, txt)
    for line in txt.splitlines():
        if line.startswith('```'): incode=not incode; continue
        if incode: continue
        m=re.match(r'^(#{1,6})\s+(.*)$', line)
        if m:
            h=m.group(2).strip()
            h=re.sub(r'`','',h)
            i=''.join(c for c in h.lower().replace(' ','-') if c.isalnum() or c in '-_')
            base=i; n=1
            while i in out: i=f"{base}-{n}"; n+=1
            out.add(i)
    return out, txt
bad=0
files=[f for f in os.listdir(root) if f.endswith('.md')]
for f in files:
    p=os.path.join(root,f)
    _, txt = ids(p)
    incode=False
    for ln,line in enumerate(txt.splitlines(),1):
        if line.startswith('```'): incode=not incode; continue
        if incode: continue
        line2=re.sub(r'`[^`]*`','',line)
        for m in re.finditer(r'\]\(([^)\s]+)\)', line2):
            t=m.group(1)
            if re.match(r'^(https?|mailto):',t): continue
            path,_,anc=t.partition('#')
            target=os.path.normpath(os.path.join(root, path)) if path else p
            if not target.startswith(root) or not os.path.exists(target):
                print(f"{f}:{ln}: missing file {t}"); bad+=1; continue
            if anc:
                if anc not in ids(target)[0]:
                    print(f"{f}:{ln}: missing anchor {t}"); bad+=1
# SUMMARY entries
for m in re.finditer(r'\]\(([^)]+)\)', open(os.path.join(root,'SUMMARY.md')).read()):
    if not os.path.exists(os.path.join(root,m.group(1))): print("SUMMARY missing", m.group(1)); bad+=1
listed=set(re.findall(r'\]\(([^)]+)\)', open(os.path.join(root,'SUMMARY.md')).read()))
for f in files:
    if f!='SUMMARY.md' and f not in listed: print("not in SUMMARY:", f); bad+=1
# README links
for ln,line in enumerate(open('README.md').read().splitlines(),1):
    for m in re.finditer(r'\]\(([^)\s]+)\)', line):
        t=m.group(1)
        if re.match(r'^(https?|mailto):',t): continue
        if not os.path.exists(t.partition('#')[0]): print("README missing",t); bad+=1
print("bad:",bad)
sys.exit(1 if bad else 0)
