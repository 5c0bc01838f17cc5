// Keyboard navigation of the thumbnail grid: arrows move the focus, Enter opens (links do that natively).
const links = [...document.querySelectorAll("#thumbs a.thumb")];
function columns() {
  if (links.length < 2) return 1;
  const top = links[0].getBoundingClientRect().top;
  const idx = links.findIndex((a) => a.getBoundingClientRect().top !== top);
  return idx === -1 ? links.length : idx;
}
document.addEventListener("keydown", (event) => {
  if (event.target instanceof HTMLSelectElement || event.target instanceof HTMLInputElement) return;
  const step = { ArrowRight: 1, ArrowLeft: -1, ArrowDown: columns(), ArrowUp: -columns() }[event.key];
  if (step === undefined || !links.length) return;
  const current = links.indexOf(document.activeElement);
  const next = Math.min(links.length - 1, Math.max(0, current === -1 ? 0 : current + step));
  links[next].focus();
  event.preventDefault();
});
// A filter applies as soon as it is chosen (a listener here, not an inline handler: the CSP allows no inline script).
for (const select of document.querySelectorAll("form.filters select")) {
  select.addEventListener("change", () => select.form.submit());
}
