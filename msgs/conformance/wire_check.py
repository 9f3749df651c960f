"""Independent reader/writer of the ascent wire format, written from msgs/WIRE.md alone.

Decodes every golden vector in the folder given as argument with struct.unpack, re-encodes
it and checks the bytes are identical. Run by msgs/tests/python_wire.rs.
"""
import struct, glob, os, sys
class R:
    def __init__(s,b): s.b=b; s.o=0
    def u(s,fmt):
        v=struct.unpack_from('<'+fmt,s.b,s.o); s.o+=struct.calcsize('<'+fmt); return v if len(v)>1 else v[0]
    def string(s):
        n=s.u('Q'); v=s.b[s.o:s.o+n].decode(); assert len(s.b[s.o:s.o+n])==n; s.o+=n; return v
    def vec(s,t):
        n=s.u('Q'); return [s.u(t) for _ in range(n)]
def W(fmt,*v): return struct.pack('<'+fmt,*v)
def ws(x): e=x.encode(); return W('Q',len(e))+e
def wv(t,xs): return W('Q',len(xs))+b''.join(W(t,x) for x in xs)

def header(r):
    ver,seq,t=r.u('HQd'); assert ver==3; return (ver,seq,t,r.string())
def wh(h): return W('HQd',*h[:3])+ws(h[3])

fixed={'Sensors':'Q8d','Truth':'Q9d','Estimate':'Q7dI','ModelFactors':'3dQB','Command':'Q2dI'}
def dec(name,b):
    r=R(b); h=header(r)
    if name in fixed: body=('f',r.u(fixed[name]))
    elif name=='Reference':
        f=r.u('Q6d'); mf=r.vec('d'); md=r.vec('I'); ch=[r.vec('d') for _ in range(10)]
        body=('r',f,mf,md,ch)
    elif name=='PlannerStatus':
        f=r.u('QdIII4d'); n=r.u('Q'); att=[r.u('IIdII3d') for _ in range(n)]
        body=('p',f,att,r.string())
    elif name=='SessionControl':
        tag=r.u('I'); body=('s',tag,r.string() if tag==1 else None)
    elif name=='NodeStatus': body=('n',r.string(),r.u('IQ'),r.string())
    elif name=='PlantDone': body=('d',r.u('Qd'),r.string())
    elif name=='CampaignCase': body=('cc',r.string(),r.u('QIId'),r.string())
    elif name=='CaseAck': body=('ca',r.string(),r.u('QI'))
    elif name=='CaseResult':
        c=r.string(); f=r.u('QII6dII'); ms=r.vec('d'); wall=r.u('d'); some=r.u('B'); assert some in (0,1)
        budget=r.u('16d') if some else None
        body=('cr',c,f,ms,wall,budget,r.string())
    assert r.o==len(b),(name,r.o,len(b))
    return h,body
def enc(name,h,body):
    out=wh(h)
    k=body[0]
    if k=='f': out+=W(fixed[name],*body[1])
    elif k=='r':
        out+=W('Q6d',*body[1])+wv('d',body[2])+wv('I',body[3])+b''.join(wv('d',c) for c in body[4])
    elif k=='p': out+=W('QdIII4d',*body[1])+W('Q',len(body[2]))+b''.join(W('IIdII3d',*a) for a in body[2])+ws(body[3])
    elif k=='s': out+=W('I',body[1])+(ws(body[2]) if body[1]==1 else b'')
    elif k=='n': out+=ws(body[1])+W('IQ',*body[2])+ws(body[3])
    elif k=='d': out+=W('Qd',*body[1])+ws(body[2])
    elif k=='cc': out+=ws(body[1])+W('QIId',*body[2])+ws(body[3])
    elif k=='ca': out+=ws(body[1])+W('QI',*body[2])
    elif k=='cr':
        out+=ws(body[1])+W('QII6dII',*body[2])+wv('d',body[3])+W('d',body[4])
        out+=(W('B',1)+W('16d',*body[5])) if body[5] is not None else W('B',0)
        out+=ws(body[6])
    return out
folder = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), '..', 'golden')
files = sorted(glob.glob(os.path.join(folder, '*.hex')))
assert files, 'no golden vectors in ' + folder
for p in files:
    name=os.path.basename(p)[:-4]
    b=bytes.fromhex(open(p).read())
    h,body=dec(name,b)
    assert enc(name,h,body)==b, name
    print(name,len(b),h,str(body)[:100])
