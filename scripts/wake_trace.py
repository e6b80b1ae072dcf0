#!/usr/bin/env python3
"""Kernel-side timing of the controller's and cyclictest's wake-ups from an ftrace text dump.

Capture (root; CPU N = the --cpu of scripts/latency.sh; here CPU 0, mask 1):

    cd /sys/kernel/tracing
    echo 0 > tracing_on; echo > trace; echo 1 > tracing_cpumask; echo 100000 > buffer_size_kb
    echo > set_event
    for e in sched:sched_switch sched:sched_waking timer:hrtimer_expire_entry \
             irq_vectors:local_timer_entry irq_vectors:call_function_single_entry \
             irq_vectors:call_function_entry irq_vectors:reschedule_entry irq:softirq_entry; do
        echo $e >> set_event; done
    echo 1 > tracing_on
    scripts/latency.sh --cpu 0            # or --soak --cpu 0
    echo 0 > tracing_on; cat trace > /tmp/trace.txt
    scripts/wake_trace.py /tmp/trace.txt

For every thread named controller or cyclictest woken by an hrtimer (grouped by kernel
priority; 19 is SCHED_FIFO 80) it prints: the spread of the timer interrupt's phase in the
20 ms period (relative to its earliest, so the absolute offset to the deadline is not in it),
the time from the timer's expiry to the switch into the thread, how often the CPU was idle
when the timer fired, and the other interrupts between expiry and switch (session 16).
"""
import collections
import re
import statistics
import sys
lines=open(sys.argv[1]).read().splitlines()
ev=[]
pat=re.compile(r'^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+(\S+)\s+([\d.]+):\s+(\w+):\s*(.*)$')
for l in lines:
    m=pat.match(l)
    if m: ev.append((float(m.group(5)), m.group(1), int(m.group(2)), m.group(6), m.group(7)))
# find pids
pids={}
for t,comm,pid,name,args in ev:
    if name=='sched_waking':
        c=re.search(r'comm=(\S+) pid=(\d+) prio=(\d+)',args)
        if c and c.group(1) in ('controller','cyclictest'): pids.setdefault(c.group(1)+':'+c.group(3),set()).add(int(c.group(2)))
print(pids)
targets={}
for k,v in pids.items():
    for p in v: targets[p]=k
res=collections.defaultdict(list)
last_expire=None; last_timer=None; running='?'
pending={}
for i,(t,comm,pid,name,args) in enumerate(ev):
    if name=='local_timer_entry': last_timer=(t,comm)
    elif name=='hrtimer_expire_entry' and 'hrtimer_wakeup' in args:
        now=int(re.search(r'now=(\d+)',args).group(1)); last_expire=(t,now,comm)
    elif name=='sched_waking':
        c=re.search(r'pid=(\d+)',args); p=int(c.group(1))
        if p in targets and last_expire and t-last_expire[0]<0.001:
            pending[p]=dict(t_exp=last_expire[0], now=last_expire[1], interrupted=last_expire[2], t_wk=t, t_irq=last_timer[0] if last_timer else None, between=[])
    elif name=='sched_switch':
        m=re.search(r'prev_comm=(.+?) prev_pid=(\d+).*next_comm=(.+?) next_pid=(\d+)',args)
        np_=int(m.group(4))
        if np_ in pending:
            d=pending.pop(np_); d['t_sw']=t; d['prev']=m.group(1); res[targets[np_]].append(d)
    for p in pending:
        if name in ('irq_handler_entry','softirq_entry','call_function_entry','call_function_single_entry','reschedule_entry','local_timer_entry') and t>pending[p]['t_exp']:
            pending[p]['between'].append(name+':'+args[:30])
P=20_000_000
for k,L in res.items():
    ph=[d['now']%P for d in L]
    base=min(ph)
    lat=[(d['now']%P-base)/1e3 for d in L]
    sw=[(d['t_sw']-d['t_exp'])*1e6 for d in L]
    irq=[(d['t_exp']-d['t_irq'])*1e6 for d in L if d['t_irq']]
    idle=sum(1 for d in L if d['interrupted'].startswith('<idle>'))
    print(f"{k}: {len(L)} wakes; timer-fire phase spread p50 {statistics.median(lat):.1f} p99 {sorted(lat)[int(.99*len(lat))]:.1f} us; irq->expire p50 {statistics.median(irq):.1f}; expire->switch p50 {statistics.median(sw):.1f} p99 {sorted(sw)[int(.99*len(sw))]:.1f} max {max(sw):.1f} us; interrupted idle {idle}/{len(L)}")
    c=collections.Counter(); 
    for d in L: c.update(set(x.split(':')[0]+':'+x.split(':')[1][:12] for x in d['between']))
    print("   events between expire and switch:", c.most_common(6))
    c2=collections.Counter(d['interrupted'] for d in L); print("   interrupted:", c2.most_common(5))
