(async () => {
  await initI18n();
  const config = new Map();
  const appConfiguration = {
    get: (k) => config.get(k),
    set: async (k, v) => { config.set(k, v); },
    addChangeListener() {},
    removeChangeListener() {},
  };
  const layouts = new Map();
  const layoutStorage = {
    list: async (ns) => [...layouts.values()].filter((l) => l.ns === ns).map((l) => l.layout),
    get: async (ns, id) => layouts.get(ns + "/" + id)?.layout,
    put: async (ns, layout) => { layouts.set(ns + "/" + layout.id, { ns, layout }); return layout; },
    delete: async (ns, id) => { layouts.delete(ns + "/" + id); },
  };
  const dataSources = [new RemoteDataSourceFactory(), new FoxgloveWebSocketDataSourceFactory()];
  ReactDOM.render(React.createElement(App, {
    deepLinks: [window.location.href], appConfiguration, dataSources, layoutStorage, extensionLoaders: [],
    enableGlobalCss: true,
  }), document.getElementById("root"));
})();
