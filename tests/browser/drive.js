// Drives the report as a user would, once its interactive charts are
// built, and writes what it saw on <body data-test="…"> as JSON for the
// test to read. PEAK_HZ and PEAK_DB (a closed loop's certified peak, from
// summary.json) and FIGURE (its figure's id) are filled in by the test.
(function () {
  'use strict';
  var out = { toc: [], errors: [] };

  function clientX(svg, value) {
    var plot = svg.getAttribute('data-plot').split(' ').map(Number);
    var range = svg.getAttribute('data-x-range').split(' ').map(Number);
    var log = svg.getAttribute('data-x-log') === 'true';
    var f = log ? Math.log10 : function (v) { return v; };
    var box = svg.getBoundingClientRect(), k = box.width / svg.viewBox.baseVal.width;
    var t = (f(value) - f(range[0])) / (f(range[1]) - f(range[0]));
    return box.left + k * (plot[0] + t * plot[2]);
  }
  function clientY(svg) {
    var plot = svg.getAttribute('data-plot').split(' ').map(Number);
    var box = svg.getBoundingClientRect(), k = box.height / svg.viewBox.baseVal.height;
    return box.top + k * (plot[1] + plot[3] / 2);
  }

  function tocLandsOnItsTarget() {
    var links = document.querySelectorAll('#contents a');
    var bottom = function () {
      return window.scrollY + window.innerHeight >= document.documentElement.scrollHeight - 2;
    };
    for (var i = 0; i < links.length; i++) {
      var id = links[i].getAttribute('href').slice(1), target = document.getElementById(id);
      if (!target) { out.toc.push(id + ': no such element'); continue; }
      links[i].click();
      var top = target.getBoundingClientRect().top;
      if (location.hash !== '#' + id || (Math.abs(top) > 12 && !bottom())) {
        out.toc.push(id + ': top at ' + top.toFixed(1) + ', hash ' + location.hash);
      }
    }
    out.links = links.length;
  }

  function zoomAndHover() {
    var figure = document.getElementById(FIGURE);
    var svg = figure.querySelector('.chart svg');
    svg.scrollIntoView();
    out.before = svg.getAttribute('data-x-range');
    for (var i = 0; i < 16; i++) {
      svg.dispatchEvent(new WheelEvent('wheel', {
        deltaY: -100, clientX: clientX(svg, PEAK_HZ), clientY: clientY(svg), bubbles: true, cancelable: true
      }));
    }
    out.after = svg.getAttribute('data-x-range');
    svg.dispatchEvent(new PointerEvent('pointermove', {
      clientX: clientX(svg, PEAK_HZ), clientY: clientY(svg), bubbles: true
    }));
    out.readout = figure.querySelector('.readout').textContent;
    var keys = figure.querySelectorAll('.key'), traces = function () {
      return svg.querySelectorAll('g[clip-path] path').length;
    };
    out.traces = [traces()];
    keys[0].click();
    out.traces.push(traces());
    out.pressed = keys[0].getAttribute('aria-pressed');
    keys[0].click();
    out.traces.push(traces());
    figure.querySelector('.reset').click();
    out.reset = svg.getAttribute('data-x-range');
  }

  function overflow() {
    out.width = document.documentElement.clientWidth;
    out.scrollWidth = document.documentElement.scrollWidth;
    out.wide = [];
    document.querySelectorAll('main > *, section > *, nav').forEach(function (e) {
      if (e.getBoundingClientRect().right > out.width + 1) out.wide.push(e.tagName + '#' + e.id + '.' + e.className);
    });
    out.scrolling = 0;
    document.querySelectorAll('.scroll').forEach(function (s) {
      if (s.scrollWidth > s.clientWidth) out.scrolling++;
    });
  }

  function paint() {
    var p = performance.getEntriesByName('first-contentful-paint')[0];
    out.first_paint_ms = p ? p.startTime : null;
  }

  function run() {
    try {
      overflow();
      paint();
      zoomAndHover();
      tocLandsOnItsTarget();
    } catch (err) {
      out.errors.push(String(err && err.stack || err));
    }
    document.body.setAttribute('data-test', JSON.stringify(out));
  }

  // Once the page has said its charts are built (or failed).
  new MutationObserver(function (_, observer) {
    if (document.body.hasAttribute('data-charts')) { observer.disconnect(); run(); }
  }).observe(document.body, { attributes: true, attributeFilter: ['data-charts'] });
})();
