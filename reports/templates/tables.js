(function(){
function key(c){var v=c.getAttribute('data-v');return v===null?c.textContent:v;}
function cmp(x,y){var nx=parseFloat(x),ny=parseFloat(y);
if(!isNaN(nx)&&!isNaN(ny))return nx-ny;if(!isNaN(nx))return -1;if(!isNaN(ny))return 1;
return x.localeCompare(y);}
document.querySelectorAll('table.sortable').forEach(function(t){
var tb=t.tBodies[0];
t.querySelectorAll('thead th').forEach(function(th){th.addEventListener('click',function(){
var i=Array.prototype.indexOf.call(th.parentNode.children,th);
var asc=th.getAttribute('aria-sort')!=='ascending';
th.parentNode.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
th.setAttribute('aria-sort',asc?'ascending':'descending');
var rows=Array.prototype.slice.call(tb.rows);
rows.sort(function(a,b){var c=cmp(key(a.cells[i]),key(b.cells[i]));return asc?c:-c;});
rows.forEach(function(r){tb.appendChild(r);});});});});
var ft=document.querySelector('table.filterable'),fv=document.getElementById('f-verdict'),
fw=document.getElementById('f-vehicle'),n=document.getElementById('shown');
if(!ft||!fv||!fw||!n)return;
function apply(){var k=0;Array.prototype.forEach.call(ft.tBodies[0].rows,function(r){
var ok=(fv.value===''||r.getAttribute('data-verdict')===fv.value)&&
(fw.value===''||r.getAttribute('data-vehicle')===fw.value);
r.classList.toggle('hidden',!ok);if(ok)k++;});n.textContent=String(k);}
fv.addEventListener('change',apply);fw.addEventListener('change',apply);apply();
})();
