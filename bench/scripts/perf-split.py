# The rows of docs/performance.md's lockstep profile: `python3 bench/scripts/perf-split.py perf.data` sums a
# `perf record -a` of one run by process (agents, world) and by what each symbol does.
import subprocess,sys,re,collections
data=sys.argv[1]
out=subprocess.run(['perf','report','-i',data,'--no-children','--sort','comm,dso,sym','--stdio','-F','overhead,comm,dso,sym'],capture_output=True,text=True).stdout
rows=[]
for line in out.splitlines():
    if not line.strip() or line.startswith('#'): continue
    m=re.match(r'\s*([\d.]+)%\s+(\S+)\s+(\S+)\s+\[(.)\]\s+(.*)$',line)
    if not m: continue
    rows.append((float(m.group(1)),m.group(2),m.group(3),m.group(4),m.group(5).strip()))
def cls(comm,dso,k,sym):
    s=sym
    if comm=='swapper': return 'idle'
    side='agent' if comm.startswith('mrv-agent') else ('world' if comm.startswith('swarm') else 'other')
    if side=='other': return 'other processes'
    if k=='k' or 'sched_yield' in s or 'syscall' == s or 'futex' in s:
        if re.search(r'sched_yield|finish_task_switch|schedule|futex|^syscall$|do_syscall_64|entry_SYSCALL|spin_unlock|spin_lock|wake_up|try_to_wake|pick_next|update_curr|yield_task|dequeue|enqueue|hrtimer',s): return side+': waiting and waking (yield, futex, context switch)'
        if re.search(r'fault|vma|folio|alloc|page|mm|pte|rmap|lru|memcg|clear_page|copy_page',s): return side+': kernel memory (mapping, faults; start-up and exit)'
        return side+': kernel, other'
    if 'clock_gettime' in s or 'Instant' in s or 'Timespec' in s: return side+': clock reads'
    if s.startswith('ipc::barrier'): return side+': barrier page'
    if side=='agent':
        if re.search(r'agents::|model::|sincos|atan|^sin|^cos|libm|nalgebra|floor|hypot|sqrt',s): return 'agent: step (estimator, controller)'
        if re.search(r'AgentPorts::receive|AgentPorts::has_sample|receive|has_chunks|has_samples|borrow_chunk|release_chunk|base_address|SegmentState|Subscriber',s): return 'agent: receive the sample'
        if re.search(r'send_then_wake|Command as core::default|loan|send|Sender|reclaim|allocate|deallocate|Chunk::new|chunk_layout|Publisher|retrieve_returned',s): return 'agent: send the command'
        if re.search(r'runtime::agent_loop|wait_for_sample',s): return 'agent: its loop'
        if re.search(r'malloc|free|memmove|memcpy|memset',s): return 'agent: copies and allocation'
        return 'agent: other'
    else:
        if re.search(r'^world::|agents::|model::|sincos|atan|floor',s): return 'world: its step (sensing, kinematics)'
        if re.search(r'validate|drop_detail|process_link|collect|LinkEnd|exchange',s): return 'world: gather and validation'
        if re.search(r'receive|has_chunks|Subscriber|SegmentState|borrow_chunk|release_chunk',s): return 'world: receive the commands'
        if re.search(r'send_then_wake|Command as core::default|loan|send|Sender|reclaim|allocate|Chunk::new|Publisher|notify|Notifier',s): return 'world: publish the samples'
        if re.search(r'recording|outputs::|bincode',s): return 'world: recording'
        if re.search(r'malloc|free|memmove|memcpy|memset',s): return 'world: copies and allocation'
        return 'world: other'
agg=collections.Counter()
for p,c,d,k,s in rows: agg[cls(c,d,k,s)]+=p
tot=sum(agg.values())
for k,v in sorted(agg.items(),key=lambda x:(x[0].split(':')[0],-x[1])): print(f"{v:6.1f} %  {k}")
print(f"{tot:6.1f} % total")
