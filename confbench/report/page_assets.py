"""The report page's style sheet and its one small script (plain JavaScript, no network)."""

CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:20px auto;max-width:1400px;
color:#1b1b1b;padding:0 16px;font-size:14px;line-height:1.4;overflow-wrap:anywhere}
h1{font-size:1.5em;margin-bottom:4px}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:1.8em}
h3{font-size:1.0em;margin:1.2em 0 .3em}
.sub{color:#444;margin-top:0}.warn{color:#a40000;font-weight:600}
table{border-collapse:collapse;margin:8px 0;font-size:12.5px;max-width:100%}
th,td{border:1px solid #d0d0d0;padding:2px 6px;text-align:left;vertical-align:top}
td:has(>.v){text-align:right}
th{background:#f2f2f2;font-weight:600;text-align:center;vertical-align:bottom}
td.name{white-space:nowrap}
table.sortable th{cursor:pointer}table.sortable th:after{content:" \\2195";color:#999;font-weight:400}
td.best .v{font-weight:700}td .ci{font-size:10.5px;color:#555;white-space:nowrap}
.mname{font-size:10.5px;color:#333}th small,.ds,.fr{font-weight:400;color:#555;font-size:11px}
table.headline{font-size:13.5px}table.headline td{padding:3px 8px}
.note{font-size:12px;color:#444;margin:3px 0}.st{color:#a40000;font-size:11px}
details{margin:4px 0}summary{cursor:pointer;padding:2px 0}details.group>summary{font-size:13px}
details.group[open]{border-left:3px solid #0072B2;padding-left:8px}
.panels{display:grid;grid-template-columns:repeat(3,minmax(0,1fr));gap:10px 14px}
figure{margin:0}figure.panel>svg{width:100%;height:auto;display:block}
svg text{font-family:inherit}.tt{font-size:11px;font-weight:600;text-anchor:middle}
.xt{font-size:9px;text-anchor:middle;fill:#333}.yt{font-size:9px;text-anchor:end;fill:#333}
.xl{font-size:9.5px;text-anchor:middle;fill:#333}.yl{font-size:9.5px;text-anchor:end}.yl.hl{font-weight:700}.ol{font-size:9px;fill:#000}
.frame{fill:none;stroke:#999;stroke-width:.8}.grid{stroke:#e4e4e4;stroke-width:.7}
.opt{stroke:#000;stroke-dasharray:5 4;stroke-width:1.3}
ul.legend{list-style:none;margin:2px 0 0;padding:0;font-size:11px;columns:2}ul.legend li{break-inside:avoid}
.controls{display:flex;flex-wrap:wrap;gap:2px 12px;font-size:12px;margin:6px 0 10px;padding:6px;background:#f7f7f7}
.controls label{white-space:nowrap}.controls button{font-size:11px}
svg.sw{vertical-align:middle;margin:0 3px}.fam{white-space:nowrap;margin-right:8px}
.maps{display:grid;grid-template-columns:repeat(auto-fill,minmax(180px,1fr));gap:6px}
figure.map img{width:100%;height:auto;display:block;border:1px solid #ddd}
figure.map figcaption{font-size:11px;color:#333}
dl{display:grid;grid-template-columns:max-content minmax(0,1fr);gap:2px 12px;margin:4px 0}
dt{font-weight:600}dd{margin:0}table.prov{font-size:11.5px}table.prov td{text-align:left}
table,dl{overflow-wrap:break-word}details details{margin-left:14px}
"""

JS = """
function cellValue(td){const v=td.querySelector('.v');const s=(v||td).textContent.trim();const x=parseFloat(s);
return isNaN(x)?s:x}
function sortTable(th){const t=th.closest('table'),i=[...th.parentNode.children].indexOf(th);
const b=t.tBodies[0],rows=[...b.rows],asc=th.dataset.asc!=='1';th.dataset.asc=asc?'1':'0';
const key=r=>r.cells[i]?cellValue(r.cells[i]):'';
rows.sort((a,c)=>{const x=key(a),y=key(c),nx=typeof x==='number',ny=typeof y==='number';
if(nx&&ny)return (x-y)*(asc?1:-1);if(nx!==ny)return nx?-1:1;return String(x).localeCompare(String(y))*(asc?1:-1)});
rows.forEach(r=>b.appendChild(r));}
function rocUpdate(){const top=document.getElementById('roc-top');const on=new Set([...document.querySelectorAll(
'input.roc-m:checked')].map(i=>i.value));document.querySelectorAll('.curve').forEach(g=>{
const show=on.has(g.dataset.m)||(top&&top.checked&&g.dataset.top==='1');g.style.display=show?'':'none'})}
function measure(){const w=document.documentElement.clientWidth;let over=0;
document.querySelectorAll('body *').forEach(el=>{const r=el.getBoundingClientRect();if(r.width>0&&r.right>w+1)over++});
const b=document.body.dataset;b.scrollWidth=String(document.documentElement.scrollWidth);b.clientWidth=String(w);
b.overflow=String(over);const ok=[...document.images].filter(i=>i.complete&&i.naturalWidth>0).length;
b.imagesOk=String(ok);b.images=String(document.images.length);}
window.addEventListener('load',()=>{document.querySelectorAll('table.sortable th').forEach(
th=>th.addEventListener('click',()=>sortTable(th)));
document.querySelectorAll('#roc-controls input').forEach(i=>i.addEventListener('change',rocUpdate));
document.querySelectorAll('#roc-controls button').forEach(btn=>btn.addEventListener('click',()=>{
document.querySelectorAll('input.roc-m').forEach(i=>{i.checked=btn.dataset.roc==='all'});
const t=document.getElementById('roc-top');if(t)t.checked=btn.dataset.roc==='all';rocUpdate()}));
if(location.hash==='#open-all')document.querySelectorAll('details').forEach(d=>d.open=true);
measure();});
"""
