// Injected by chromium_check.sh into a copy of a report: once the page says "ok", drags to orbit,
// wheels to zoom, right-drags to pan and double-clicks to reset the 3D view, then sets the status
// to "interacted". A handler that throws sets it to "error: ..." instead (the page's handlers).
(function waitForThePage() {
  const status = document.getElementById('report-status');
  if (status.textContent !== 'ok') {
    if (!status.textContent.startsWith('error')) setTimeout(waitForThePage, 50);
    return;
  }
  const canvas = document.querySelector('#view3d-canvas canvas');
  const r = canvas.getBoundingClientRect();
  const pointer = (type, x, y, button) => canvas.dispatchEvent(new PointerEvent(type, {
    clientX: r.left + x, clientY: r.top + y, button, pointerId: 1, bubbles: true}));
  for (const button of [0, 2]) {
    pointer('pointerdown', 300, 200, button);
    for (let i = 1; i <= 10; ++i) pointer('pointermove', 300 + 15 * i, 200 + 5 * i, button);
    pointer('pointerup', 450, 250, button);
  }
  canvas.dispatchEvent(new WheelEvent('wheel', {
    deltaY: -240, clientX: r.left + 300, clientY: r.top + 200, bubbles: true, cancelable: true}));
  canvas.dispatchEvent(new MouseEvent('dblclick', {bubbles: true}));
  window.dispatchEvent(new Event('resize'));
  setTimeout(() => {
    if (!window.__reportError) status.textContent = 'interacted';
  }, 100);
})();
