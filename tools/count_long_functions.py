#!/usr/bin/env python3
# Lists functions of sim/, lidar/, pipeline/ and tools/ longer than 60 lines (a top-level
# definition from its signature to the closing brace in column 0), longest first, and counts them.
# Flag registration (Add*Command) is listed too: the issue exempts it, the reader decides.
#   tools/count_long_functions.py
import re
import subprocess
import os
os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
files=subprocess.check_output(['git','ls-files','sim','lidar','pipeline','tools'],text=True).split()
res=[]
for f in files:
    if not f.endswith('.cpp'): continue
    lines=open(f).read().split('\n')
    i=0
    while i<len(lines):
        l=lines[i]
        if l and not l[0].isspace() and not l.startswith(('//','#','namespace','}','using','template','struct','class','enum','static const','const ')) and ('(' in l):
            # find opening brace
            j=i
            while j<len(lines) and not lines[j].rstrip().endswith(('{', ';', '}')):
                j+=1
            if j<len(lines) and lines[j].rstrip().endswith('}'):  # a one-line definition
                i=j+1
                continue
            if j<len(lines) and lines[j].rstrip().endswith('{'):
                k=j+1
                while k<len(lines) and lines[k]!='}': k+=1
                n=k-i+1
                name=re.sub(r'\(.*','',l)[-60:]
                if n>60: res.append((n,f,name))
                i=k
        i+=1
for n,f,name in sorted(res,reverse=True): print(n,f,name)
print(len(res),'functions over 60 lines')
