// Client-side navigation. The pages call navigate(); the router (app.js) says, with onNavigate(),
// what a change of URL runs. Kept apart from the router so that the pages need not import the
// module that imports them.

let route = () => {};

/** Sets what runs when the URL changes (the router's route()). */
export function onNavigate(fn) { route = fn; }

/** Client-side navigation to a /ui/ URL. */
export function navigate(href, { replace = false } = {}) {
  if (replace) history.replaceState(null, '', href); else history.pushState(null, '', href);
  route();
  if (!replace) document.getElementById('main').focus({ preventScroll: true });
}
